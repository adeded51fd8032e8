# Tabular Q-learning of every agent (SPEC section 4; paper eq. for Q-learning).
agents:
  alpha: 0.1       # learning rate (paper)
  gamma: 0.9       # discount factor (paper)
  epsilon: 0.1     # epsilon-greedy exploration (paper)
  carry_q: false   # keep Q-tables across runs of one sweep cell
  initial_q: 0.0
  # State buckets: upper edges, the last bucket is open-ended.
  distance_buckets_m: [2.0, 10.0, 30.0]        # 0: within task radius ... 3: far; 4: no target
  trust_buckets: [0.33, 0.66]                  # low / mid / high pooled trust
  skill_match_buckets: [-0.1, 0.1]             # skill - difficulty: below / near / above
  rewards:
    success_per_complexity: 1.0   # success reward = this * complexity
    failure: -0.5
    move: -0.01                   # a useful step toward the target
    wasted_move: -0.1             # MOVE without a target or already at it
    invalid_perform: -0.3
    wait: -0.02
    refused: -0.05                # an overridden PERFORM (the agent could not have known)
