# Medium team of the paper: 5 humans, 5 robots (UAV, UGV, UAV, ...), rough terrain.
team:
  name: 5h5r
  humans: 5
  robots: 5
  terrain: rough
