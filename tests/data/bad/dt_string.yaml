time:
  dt: fast
