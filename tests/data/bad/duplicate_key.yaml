# expect: noise: given twice (at lines 3 and 4); YAML would keep only the last
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.1}
noise: {Z: 1.0e-3}
noise: {Z: 2.0e-3}
