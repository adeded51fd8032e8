# Obstacle-dense terrain (SPEC section 3): random rectangles cover ~15% of the
# 1 m grid; ground agents plan around them, UAVs fly straight; tasks +0.1 harder.
terrain:
  name: obstacle_dense
  ground_speed_factor: 1.0
  task_difficulty: 0.1
  obstacle_fraction: 0.15
  obstacle_min_side_m: 2
  obstacle_max_side_m: 8
