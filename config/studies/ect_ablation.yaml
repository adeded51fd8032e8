# Which of ECT's parts carries its gain: ECT with each part switched off alone (config/models/ect.yaml
# holds the switches; their defaults are the paper's ECT), and NoTrust for scale, on every team.
#   mhmr study run config/studies/ect_ablation.yaml --out results/ect_ablation
description: >
  ECT with one part switched off at a time - the three facets (one trust value instead), the
  adaptive learning rate (fixed alpha_base), the selective decay (none), the override
  (should_attempt_task never refuses), the world's skill learning (off) - against full ECT.
grid:
  team: [2h2r, 5h5r, 10h10r]
fixed: {model: ect}
variants:
  full: {}
  single_trust: {models.ect.facets: single}
  fixed_rate: {models.ect.adaptive_rate: false}
  no_decay: {models.ect.decay: none}
  no_override: {models.ect.override: false}
  no_skill_learning: {world.skill_learning: "off"}
  notrust: {model: notrust}
runs: 30
seed: 0
chunk_runs: 10
metrics: [success_rate, mean_completion_time_s, error_rate, trust_overrides, trust_calibration_error]
comparisons: {baseline: {variant: full}}
claims:
  - {metric: success_rate, higher: {variant: full}, than: {variant: notrust}, per: team}
  - {metric: success_rate, higher: {variant: full}, than: {variant: single_trust}, per: team}
  - {metric: success_rate, higher: {variant: full}, than: {variant: fixed_rate}, per: team}
  - {metric: success_rate, higher: {variant: full}, than: {variant: no_decay}, per: team}
  - {metric: success_rate, higher: {variant: full}, than: {variant: no_override}, per: team}
  - {metric: success_rate, higher: {variant: full}, than: {variant: no_skill_learning}, per: team}
