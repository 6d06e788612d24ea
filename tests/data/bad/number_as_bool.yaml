signal:
  enabled: 1
