# Case study C (paper section 7): a list of heuristics for MHA* planning a 4-link
# arm through the gap between two blocks. Paper sizes: train 675, validation
# 193, test 96; L = 100 (99 attractors + no heuristic); B = 3; phi = HoG, d = 1620.
# The lattice moves one joint one step at a time (connectivity: one_joint), the
# reading of the paper's "connectivity of 2^4" that reproduces its cost scale;
# all_joints (every joint one step at once) reaches 1/8 of the states and no
# search reaches the 10,000-expansion cap.
domain: heuristics
seed: 1
sample:
  n_train: 675
  n_validation: 193
  n_test: 96
library:
  n_attractors: 99
  include_no_heuristic: true
costs:
  max_expansions: 10000
  scale_max: 10.0
  w1: 2.0
  w2: 2.0
  connectivity: one_joint
train:
  budget: 3
  surrogates: [hinge, square]
  lambdas: [0.001, 0.01, 0.1, 1, 10, 100, 1000]
