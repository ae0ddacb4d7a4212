# expect: controller: R[0]: not positive definite
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
controller: {Q: 1.0, R: 0.0}
