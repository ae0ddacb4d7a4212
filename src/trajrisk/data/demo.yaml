# trajrisk demo: a ground robot crossing the unit square between seven polygons
# (the setting of Patil and Tanaka, Sec. IV). The plan threads four narrow gaps
# in 64 steps, so the bounds differ visibly (collision probability about 0.19).
workspace: {low: [0, 0], high: [1, 1]}
obstacles:
  - vertices: [[0.15, 0.22], [0.36, 0.17], [0.40, 0.38], [0.20, 0.44]]
  - vertices: [[0.50, 0.04], [0.76, 0.10], [0.60, 0.30]]
  - vertices: [[0.46, 0.44], [0.60, 0.40], [0.70, 0.50], [0.62, 0.64], [0.48, 0.60]]
  - vertices: [[0.08, 0.58], [0.30, 0.54], [0.34, 0.76], [0.14, 0.80]]
  - vertices: [[0.76, 0.26], [0.95, 0.30], [0.90, 0.50], [0.78, 0.45]]
  - vertices: [[0.40, 0.79], [0.60, 0.74], [0.55, 0.95]]
  - box: {low: [0.76, 0.62], high: [0.92, 0.80]}
plan:
  waypoints: [[0.05, 0.05], [0.44, 0.12], [0.47, 0.36], [0.72, 0.42], [0.73, 0.56], [0.69, 0.68], [0.72, 0.86], [0.95, 0.95]]
  step: 0.025
model: ground_robot
noise: {Z: 1.0e-3, V: 1.0e-3}
controller: {Q: 1.0, R: 1.0}
monte_carlo: {samples: 100000, seed: 0}
