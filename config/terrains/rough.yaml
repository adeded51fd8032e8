# Rough terrain (SPEC section 3): ground agents at 0.7x speed, tasks +0.05 harder.
terrain:
  name: rough
  ground_speed_factor: 0.7
  task_difficulty: 0.05
  obstacle_fraction: 0.0
