# expect: plan: starts on the boundary of obstacles[0] at [0.3, 0.4] (obstacles are closed: touching is a collision)
obstacles:
  - box: {low: [0.3, 0.3], high: [0.5, 0.5]}
plan: {waypoints: [[0.3, 0.4], [0.9, 0.9]], step: 0.1}
