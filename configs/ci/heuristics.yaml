# Case study C reduced for CI (about a minute on 2 cores): fewer environments,
# the full library and features, a shorter lambda grid; the default lattice
# (connectivity: one_joint), whose costs stage takes most of the time.
name: ci-heuristics
domain: heuristics
seed: 1
sample:
  n_train: 300
  n_validation: 100
  n_test: 100
train:
  budget: 3
  lambdas: [0.01, 1, 100]
evaluate:
  bootstrap: 200
report:
  figures: 2
