# Monir et al. 2020 step-function trust (SPEC section 6.2; paper eq. T(t), Rabby et al. 2020).
monir:
  epsilon: 0.2                  # SPEC 6.2: eps (0.2), trust in the predictable region
  c: 3.0                        # SPEC 6.2: c = 3, slope of tanh(c (p - f_D))
  fp_ratio: 0.2                 # SPEC 6.2: f_P = 0.2 h
  fd_ratio: 0.7                 # SPEC 6.2: f_D = 0.7 h
  f_faith: 0.9                  # SPEC 6.2: f_F = 0.9
  prior_performance: 0.5        # our choice; paper silent: p before any observation (an even-chance
                                # performance puts a new robot in the dependable region, as Rabby et al. say it starts)
  prior_human_performance: 0.5  # our choice; paper silent: h before any human outcome is seen
