# Case study D reduced for CI (about a minute on 2 cores): fewer environments,
# the full library of Table 11 and the full features, a fifth of each planner's
# calibrated work budget, a shorter lambda grid.
name: ci-planners
domain: planners
seed: 1
sample:
  n_train: 200
  n_validation: 60
  n_test: 60
costs:
  budget: calibrated
  budget_scale: 0.2
train:
  budget: 3
  lambdas: [0.01, 1, 100]
  bias: [1, 42]
evaluate:
  bootstrap: 200
report:
  figures: 2
