# expect: expected a mapping, got a list
- workspace: {low: [0, 0], high: [1, 1]}
