# expect: monte_carlo.samples: expected a non-negative integer, got '1.5e2x'
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.1}
monte_carlo: {samples: 1.5e2x}
