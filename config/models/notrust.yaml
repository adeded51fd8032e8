# NoTrust baseline (SPEC section 6.1; paper "No-trust baseline model").
notrust:
  constant: 0.5   # SPEC 6.1: "trust constant 0.5"
