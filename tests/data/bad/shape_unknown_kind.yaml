cells:
  - shape: {kind: square, R: 5}
