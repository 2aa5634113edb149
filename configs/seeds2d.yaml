# Case study A (paper section 5): a list of CHOMP seeds for a 2D point robot
# among 21 squares. Paper sizes: train 700, validation 200, test 100; L = 39
# (iterative library addition); B = 3; phi(x, xi) of 73 dimensions.
domain: seeds2d
seed: 1
sample:
  n_train: 700
  n_validation: 200
  n_test: 100
library:
  size: 39
train:
  budget: 3
  surrogates: [hinge, square]
  lambdas: [0.001, 0.01, 0.1, 1, 10, 100, 1000]
  loss_regression: true
  appended: true
