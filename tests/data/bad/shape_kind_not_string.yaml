cells:
  - shape: {kind: 3, R: 5}
