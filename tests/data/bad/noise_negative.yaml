# expect: noise: Z[0]: not positive semidefinite
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
noise: {Z: -1.0e-3, V: 1.0e-3}
