# expect: plan.steps: 10000000 steps is more than the limit of 100000 (raise it with plan.max_steps)
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], steps: 10000000}
