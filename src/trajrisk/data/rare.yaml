# A rare collision (about 9e-4): a straight plan past one box at a distance of
# 0.045, about 3.6 standard deviations of the final position.
workspace: {low: [0, 0], high: [1, 1]}
obstacles:
  - box: {low: [0.45, 0.545], high: [0.65, 0.75]}
plan:
  waypoints: [[0.05, 0.5], [0.95, 0.5]]
  step: 0.02
