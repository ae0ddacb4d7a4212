# expect: workspace.high: missing
workspace: {low: [0, 0]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
