substrate:
  E_s: .nan
