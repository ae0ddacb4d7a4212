# expect: system: give either system or model/noise, not both
workspace: {low: [0, 0], high: [1, 1]}
plan: {states: [[0.1, 0.1], [0.2, 0.2]]}
model: ground_robot
system: {A: [[1, 0], [0, 1]], B: [[1, 0], [0, 1]], W: 1.0e-3, V: 1.0e-3, position: [[1, 0], [0, 1]]}
