# Xu & Dudek 2015 OPTIMo histogram Bayes filter (SPEC section 6.3; paper eqs. P(t_k, ...) and O(...)).
# OPTIMo fits its weights per user; these are our choice (paper silent on values), picked so that
# P = 0.5 leaves the predicted mean in place and success/failure are equally informative at t = 0.5.
xu_dudek:
  bins: 101                # SPEC 6.3: "e.g. 101 bins" on [0, 1]
  w_tb: -0.05              # our choice: bias of the trust transition
  w_tp: 0.1                # our choice: weight of performance p_k (shift -0.05 .. +0.05)
  w_td: 0.05               # our choice: weight of the performance change p_k - p_{k-1}
  sigma_t: 0.05            # our choice: sd of the transition Gaussian
  w_ob: -3.0               # our choice: S(w_ob + w_ot t) = 0.5 at t = 0.5
  w_ot: 6.0                # our choice: success likelihood rises with trust
  prior_mean: 0.5          # our choice; paper silent: initial belief N(0.5, 0.25) truncated to [0, 1]
  prior_sd: 0.25
  prior_performance: 0.5   # our choice: p_{k-1} before the first observation
