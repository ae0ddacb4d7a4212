# expect: plan.waypoints: need at least two points
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1]], step: 0.05}
