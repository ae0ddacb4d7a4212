# expect: plan.step: 1e-09 gives 1131370850 steps, more than the limit of 100000 (raise it with plan.max_steps)
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 1.0e-9}
