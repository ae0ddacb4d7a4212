# expect: controller.Q: expected shape (2, 2), got (3, 3)
workspace: {low: [0, 0], high: [1, 1]}
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.05}
controller: {Q: [[1, 0, 0], [0, 1, 0], [0, 0, 1]], R: 1.0}
