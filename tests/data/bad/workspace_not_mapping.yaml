# expect: workspace: expected a mapping
workspace: [0, 1]
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
