channel:
  x_start: 100
