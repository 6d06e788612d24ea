motility:
  mechanism: haptotaxis
