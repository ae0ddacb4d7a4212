# expect: obstacles[0].vertices: a 2-dimensional polytope needs at least 3 vertices
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
obstacles:
  - vertices: [[0.6, 0.2], [0.8, 0.2]]
