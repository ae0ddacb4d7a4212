# expect: plan: leaves the workspace at step
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [1.2, 0.5]], step: 0.05}
