# expect: obstacles[0].box.high: missing
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
obstacles:
  - box: {low: [0.6, 0.2]}
