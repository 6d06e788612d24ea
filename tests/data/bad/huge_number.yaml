substrate:
  E_s: 1e400
