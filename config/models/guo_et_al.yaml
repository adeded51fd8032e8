# Guo et al. 2023 TIP trust inference and propagation (SPEC section 6.6; paper eqs. guo_main, guo_alpha_beta).
# Values are our choice (paper silent; TIP fits them per participant).
guo_et_al:
  alpha0: 1.0        # our choice: Beta(1, 1) prior on human -> agent trust
  beta0: 1.0
  s: 1.0             # SPEC 6.6: direct alpha += s P
  f: 1.0             # SPEC 6.6: direct beta += f (1 - P)
  s_hat: 1.0         # SPEC 6.6: propagated alpha += s_hat t_xy max(0, D)
  f_hat: 1.0         # SPEC 6.6: propagated beta += f_hat t_xy max(0, -D)
  peer_alpha0: 1.0   # our choice: Beta(1, 1) prior on human -> human trust t_xy
  peer_beta0: 1.0
  s_rep: 1.0         # our choice: alpha_xy += s_rep (1 - |r_yA - P|) when x's own observation matches y's report
  f_rep: 1.0         # our choice: beta_xy += f_rep |r_yA - P|
