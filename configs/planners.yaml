# Case study D (paper section 8): a list of sampling-based planners for a 2D
# point robot among discs. Paper sizes: train 579, validation 166, test 82;
# L = 100 (the planners of Table 11); B = 3; phi = HoG of a 440 x 440 image, d = 1764.
# Each planner gets the state checks OMPL's C++ version does in the paper's 0.05 s
# (costs.budget: calibrated; see src/domains/planners/calibration.rs).
domain: planners
seed: 1
sample:
  n_train: 579
  n_validation: 166
  n_test: 82
costs:
  budget: calibrated
train:
  budget: 3
  surrogates: [hinge, square]
  lambdas: [0.001, 0.01, 0.1, 1, 10, 100, 1000]
  # The bias feature's value, chosen per level on validation: 1, or about sqrt(d)
  # (42 for d = 1764), which lets each planner keep a prior preference against the
  # regulariser (see README, case D).
  bias: [1, 42]
