"""Planning: world file -> inflated occupancy grid -> Dijkstra / A* -> pruned path -> minimum-snap
trajectory with optimized segment times and collision-driven waypoint insertion.

  world.py                 world files (.yaml, .txt, .json) -> World of axis-aligned boxes
  grid.py                  World -> inflated voxel OccupancyGrid
  search.py                Dijkstra / A* on the 26-connected grid (numba)
  geometry.py, prune.py    exact segment-versus-box tests; dropping needless waypoints
  minsnap.py               minimum-snap piecewise polynomials (banded Cholesky)
  timealloc.py             segment times: the study's descent or L-BFGS-B
  trajectory_collision.py  exact polynomial-versus-box collision check
  planner.py               plan(): all of the above
"""
