signal:
  D: 0
