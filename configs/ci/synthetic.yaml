name: ci-synthetic
domain: synthetic
seed: 7
sample:
  n_train: 200
  n_validation: 60
  n_test: 100
train:
  lambdas: [0.01, 1, 100]
evaluate:
  bootstrap: 200
