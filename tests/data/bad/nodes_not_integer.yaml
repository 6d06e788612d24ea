cell_defaults:
  n_nodes: 40.5
