# expect: plan: starts inside obstacles[0]
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.7, 0.3], [0.9, 0.9]], step: 0.05}
obstacles:
  - vertices: [[0.6, 0.2], [0.8, 0.2], [0.8, 0.4], [0.6, 0.4]]
