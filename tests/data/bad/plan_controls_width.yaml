# expect: plan.controls: rows have 3 columns but the model has 2 inputs
plan: {states: [[0.1, 0.1], [0.2, 0.2], [0.3, 0.3]], controls: [[0.1, 0.1, 0.0], [0.1, 0.1, 0.0]]}
