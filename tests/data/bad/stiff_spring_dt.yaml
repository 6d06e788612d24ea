time:
  dt: 0.5
cell_defaults:
  E_c: 5
