# expect: workspace: has 4 coordinates; trajrisk supports 2D and 3D workspaces
workspace: {low: [0, 0, 0, 0], high: [1, 1, 1, 1]}
obstacles:
  - box: {low: [0.4, 0.4, 0.4, 0.4], high: [0.6, 0.6, 0.6, 0.6]}
plan: {waypoints: [[0.1, 0.1, 0.1, 0.1], [0.9, 0.9, 0.9, 0.9]], step: 0.1}
