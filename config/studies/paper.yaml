# The paper's experiment as a study (paper section III-B): 7 models x 3 teams x 50 runs.
# Its per_run.csv is byte for byte that of `mhmr sweep` with the same seed.
#   mhmr study run config/studies/paper.yaml --out results/paper
description: The paper's design, 7 trust models x 3 teams (each on its own terrain) x 50 runs.
grid:
  team: [2h2r, 5h5r, 10h10r]
  model: [notrust, monir, xu_dudek, guo_yang, ali_et_al, guo_et_al, ect]
runs: 50
seed: 0
chunk_runs: 10
metrics: [success_rate, mean_completion_time_s, error_rate, agent_utilization, trust_overrides]
comparisons: {baseline: {model: notrust}}
claims:
  - {metric: success_rate, higher: {model: ect}, than: {model: notrust}, per: team}
