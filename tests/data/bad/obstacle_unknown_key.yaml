# expect: obstacles[0].verts: unknown key
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
obstacles:
  - verts: [[0.6, 0.2], [0.8, 0.2], [0.8, 0.4]]
