# Large team of the paper: 10 humans, 10 robots, obstacle-dense terrain.
team:
  name: 10h10r
  humans: 10
  robots: 10
  terrain: obstacle_dense
