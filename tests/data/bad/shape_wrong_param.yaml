cells:
  - shape: {kind: circle, a: 5}
