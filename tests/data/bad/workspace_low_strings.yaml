# expect: workspace.low: expected numbers
workspace: {low: [a, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
