cells:
  - centre: [60, 60]
    n_nodes: 2
