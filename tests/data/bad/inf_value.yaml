substrate:
  E_s: .inf
