cells:
  - centre: [30, 30]
  - centre: [80, 80]
    shape: {kind: ellipse, a: -1, b: 4}
