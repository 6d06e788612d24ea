signal:
  sources:
    - {x: 60, y: 60, k: -2.5}
