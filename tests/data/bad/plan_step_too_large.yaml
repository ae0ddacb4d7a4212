# expect: plan.step: 5 is larger than the path length
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 5}
