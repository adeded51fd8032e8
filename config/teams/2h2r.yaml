# Small team of the paper: 2 humans, 2 robots (UAV, UGV), flat terrain.
team:
  name: 2h2r
  humans: 2
  robots: 2
  terrain: flat
