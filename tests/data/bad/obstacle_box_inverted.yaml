# expect: obstacles[0].box: high[0] = 0.1 must be greater than low[0] = 0.6
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
obstacles:
  - box: {low: [0.6, 0.2], high: [0.1, 0.4]}
