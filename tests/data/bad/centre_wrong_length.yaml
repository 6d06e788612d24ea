cells:
  - centre: [60, 60, 0]
