# expect: plan: missing
workspace: {low: [0, 0], high: [1, 1]}
obstacles:
  - vertices: [[0.6, 0.2], [0.8, 0.2], [0.8, 0.4], [0.6, 0.4]]
