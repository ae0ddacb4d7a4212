# expect: noise.Z: expected numbers, got a string
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
noise: {Z: big, V: 1.0e-3}
