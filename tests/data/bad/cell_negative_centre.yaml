cells:
  - centre: [-20, 60]
