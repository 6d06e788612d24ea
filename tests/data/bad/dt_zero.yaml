time:
  dt: 0
