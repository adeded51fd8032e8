# Flat terrain: no slow-down, no extra difficulty, no obstacles.
terrain:
  name: flat
  ground_speed_factor: 1.0
  task_difficulty: 0.0
  obstacle_fraction: 0.0
