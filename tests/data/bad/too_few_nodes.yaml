cell_defaults:
  n_nodes: 2
