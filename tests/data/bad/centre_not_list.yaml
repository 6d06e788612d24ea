cells:
  - centre: 60
