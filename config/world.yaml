# World simulation defaults (SPEC section 3; paper section III-B).
world:
  map_size_m: 100.0          # square map, origin at the lower-left corner, frame "map"
  grid_resolution_m: 1.0     # occupancy grid for obstacles and ground path planning
  max_steps: 500             # paper: "a maximum of 500 time steps"
  step_duration_s: 1.0       # paper: "each step represents 1 second"
  poi_count: 10              # paper: "A total of 10 Points of Interest"
  task_radius_m: 2.0         # an agent this close to its POI may PERFORM
  collision_radius_m: 1.0    # same-layer agents closer than this collide
  performance_noise_sd: 0.1  # Gaussian noise on P = clip(skill - d + 0.5 + noise, 0, 1)
  success_threshold: 0.5     # success iff P >= this
  base_difficulty: 0.5       # d = base + per_complexity * (complexity - 1) + terrain difficulty
  difficulty_per_complexity: 0.1
  start_spread_m: 10.0       # agents start uniformly in a square of this side at the map centre
  poi_min_separation_m: 0.0  # 0 = POIs may be anywhere free
  # Skill learning (paper: "cross-agent skill learning", SPEC section 3):
  #   auto = on only under the ECT model, as in the paper; on/off force it.
  skill_learning: auto
  skill_increment: 0.01          # per success, times complexity (larger for complex tasks)
  cross_learning_rate: 0.05      # weaker agents move this fraction toward the best skill
  skill_jitter_sd: 0.05          # per-agent Gaussian jitter around the kind's base profile
  kinds:
    # speeds and sensing ranges from the paper, section III-B
    human: {speed_mps: 1.0, sensing_range_m: 10.0, skills: {survivor: 0.8, hazard: 0.5, resource: 0.6}}
    uav:   {speed_mps: 2.0, sensing_range_m: 20.0, skills: {survivor: 0.6, hazard: 0.8, resource: 0.4}}
    ugv:   {speed_mps: 1.5, sensing_range_m: 15.0, skills: {survivor: 0.5, hazard: 0.6, resource: 0.8}}
