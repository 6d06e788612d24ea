cell_defaults:
  nu_c: 0.7
