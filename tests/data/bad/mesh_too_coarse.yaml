mesh:
  h: 100
