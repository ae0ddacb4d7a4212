# expect: plan.states: a plan needs at least two states
workspace: {low: [0, 0], high: [1, 1]}
plan: {states: [[0.1, 0.1]]}
