motility:
  beta_0: true
