# expect: plan: give exactly one of waypoints or states
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], states: [[0.1, 0.1], [0.9, 0.9]]}
