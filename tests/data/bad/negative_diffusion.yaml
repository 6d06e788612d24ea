signal:
  D: -1
