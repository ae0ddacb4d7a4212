# expect: plan.step: given twice (at lines 2 and 2); YAML would keep only the last
plan: {waypoints: [[0.1, 0.1], [0.9, 0.9]], step: 0.1, step: 0.2}
