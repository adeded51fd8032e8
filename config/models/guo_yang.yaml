# Guo & Yang 2021 Beta trust (SPEC section 6.4; paper eqs. alpha_i, beta_i, t_i).
# Guo & Yang fit priors and weights per participant; these are our choice (paper silent on values).
guo_yang:
  alpha0: 1.0   # our choice: Beta(1, 1) prior, trust 0.5 before any outcome
  beta0: 1.0
  w_s: 1.0      # our choice: alpha += w_s on success
  w_f: 1.0      # our choice: beta += w_f on failure
