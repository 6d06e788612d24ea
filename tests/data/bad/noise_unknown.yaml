motility:
  noise: per_edge
