cells:
  - centre: [50, 60]
  - centre: [58, 60]
