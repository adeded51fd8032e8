# One-at-a-time ranges of what the paper does not give: the world's difficulty offsets, its
# performance noise and skill profiles, and ECT's refusal thresholds; NoTrust vs ECT at each
# setting. Exploratory: the paired differences are Benjamini-Hochberg adjusted over the scan.
#   mhmr study run config/studies/sensitivity.yaml --out results/sensitivity
description: >
  One parameter at a time away from our defaults (variant "defaults"), NoTrust vs ECT on 5h5r
  (rough terrain); figures/diff_success_rate.png shows where ECT's advantage holds.
grid:
  model: [notrust, ect]
fixed: {team: 5h5r}
variants:
  defaults: {}
  base_difficulty_0.4: {world.base_difficulty: 0.4}
  base_difficulty_0.6: {world.base_difficulty: 0.6}
  per_complexity_0.05: {world.difficulty_per_complexity: 0.05}
  per_complexity_0.15: {world.difficulty_per_complexity: 0.15}
  noise_0.05: {world.performance_noise_sd: 0.05}
  noise_0.2: {world.performance_noise_sd: 0.2}
  skill_jitter_0: {world.skill_jitter_sd: 0.0}
  skill_jitter_0.15: {world.skill_jitter_sd: 0.15}
  same_skills:        # every kind the same profile (the mean of the paper's): nothing to tell apart
    world.kinds.human.skills: {survivor: 0.633, hazard: 0.633, resource: 0.6}
    world.kinds.uav.skills: {survivor: 0.633, hazard: 0.633, resource: 0.6}
    world.kinds.ugv.skills: {survivor: 0.633, hazard: 0.633, resource: 0.6}
  threshold_0.3: {models.ect.threshold_base: 0.3}
  threshold_0.5: {models.ect.threshold_base: 0.5}
  threshold_step_0.05: {models.ect.threshold_per_complexity: 0.05}
  threshold_step_0.15: {models.ect.threshold_per_complexity: 0.15}
runs: 30
seed: 0
chunk_runs: 10
metrics: [success_rate, mean_completion_time_s, error_rate]
comparisons: {baseline: {model: notrust}}
