# Case study A reduced for CI: fewer environments, the full library of 39 seeds.
name: ci-seeds2d
domain: seeds2d
seed: 1
sample:
  n_train: 300
  n_validation: 100
  n_test: 100
train:
  lambdas: [0.01, 1, 100]
evaluate:
  bootstrap: 200
report:
  figures: 2
