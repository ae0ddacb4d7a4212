# expect: obstacles[0].vertices: points have 3 coordinates but the workspace has 2
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
obstacles:
  - vertices: [[0.6, 0.2, 0], [0.8, 0.2, 0], [0.8, 0.4, 0], [0.6, 0.4, 1]]
