# expect: obstacles[1].vertices: not convex
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
obstacles:
  - vertices: [[0.6, 0.2], [0.8, 0.2], [0.8, 0.4], [0.6, 0.4]]
  - vertices: [[0.1, 0.5], [0.4, 0.5], [0.2, 0.6], [0.4, 0.8], [0.1, 0.8]]
