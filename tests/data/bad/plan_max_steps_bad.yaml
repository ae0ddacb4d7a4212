# expect: plan.max_steps: expected a positive integer, got -3
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.1, max_steps: -3}
