# A drone flying between two boxes in the unit cube: over the top of the first
# (0.08 above it) and past the side of the second; 45 steps, risk about 0.03.
workspace: {low: [0, 0, 0], high: [1, 1, 1]}
obstacles:
  - box: {low: [0.3, 0.3, 0.0], high: [0.5, 0.5, 0.6]}
  - box: {low: [0.6, 0.55, 0.2], high: [0.8, 0.75, 1.0]}
plan: {waypoints: [[0.1, 0.1, 0.68], [0.86, 0.45, 0.68], [0.9, 0.9, 0.5]], step: 0.03}
noise: {Z: 5.0e-3, V: 5.0e-3}
