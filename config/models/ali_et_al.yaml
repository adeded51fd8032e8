# Ali et al. 2022 capability-bounds trust (SPEC section 6.5; paper eqs. ali_main, ali_psi).
ali_et_al:
  initial_lower: 0.0   # SPEC 6.5: bounds start at (0, 1)
  initial_upper: 1.0
  rewiden: 0.1         # SPEC 6.5: when l = u, u = 0.1 (u = 0) or l = u - 0.1 (authors' bidirectional-trust code)
