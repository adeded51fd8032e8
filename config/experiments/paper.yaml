# The paper's experiment: 7 models x 3 teams x 50 runs (paper section III-B).
experiment:
  models: [notrust, monir, xu_dudek, guo_yang, ali_et_al, guo_et_al, ect]
  teams: [2h2r, 5h5r, 10h10r]
  runs: 50
  seed: 0
  baseline: notrust
  confidence: 0.95
