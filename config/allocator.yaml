# Task board and allocation policy (SPEC section 7).
allocator:
  policy: nearest_unclaimed   # nearest_unclaimed (paper default) | trust_weighted | a plugin's (mhmr policies)
  refusal_cooldown_steps: 20  # a refused (agent, POI) pair is not re-offered for this long
  failure_cooldown_steps: 0   # 0: the agent may retry the POI it just failed
  min_travel_time_s: 1.0      # trust_weighted: floor on travel time in suitability
