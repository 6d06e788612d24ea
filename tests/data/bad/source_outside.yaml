signal:
  sources:
    - {x: 200, y: 60}
