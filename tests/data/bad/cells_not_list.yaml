cells:
  centre: [60, 60]
