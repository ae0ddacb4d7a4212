# expect: plan.steps: expected a positive integer
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], steps: 2.5}
