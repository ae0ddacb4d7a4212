# A narrow corridor between two long walls: the events of consecutive steps
# overlap strongly and both walls matter at once.
workspace: {low: [0, 0], high: [1, 1]}
obstacles:
  - vertices: [[0.2, 0.53], [0.8, 0.53], [0.8, 0.7], [0.2, 0.7]]
  - vertices: [[0.2, 0.3], [0.8, 0.3], [0.8, 0.47], [0.2, 0.47]]
plan:
  waypoints: [[0.05, 0.5], [0.95, 0.5]]
  step: 0.02
noise: {Z: 1.0e-3, V: 2.0e-3}
controller: {Q: 1.0, R: 2.0}
