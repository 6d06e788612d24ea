substrate:
  nu_s: 0.5
