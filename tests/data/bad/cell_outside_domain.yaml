cells:
  - centre: [118, 60]
    shape: {kind: circle, R: 5}
