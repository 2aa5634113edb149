# Case study B (paper section 6): seed prediction for a 7-DOF manipulator, on the
# real ConSeqOpt data (data/conseqopt_manipulator, Vowpal Wabbit text). Cost is
# 1 - label (0: the seed, once optimised, solved the environment), so a list's
# loss is 1 exactly when none of its seeds solves the environment. Splits as the
# files give them: train 256, crossvalidate 54 (validation), test 212.
domain: import
seed: 1
sample:
  format: vw
  train: data/conseqopt_manipulator/traj_train.txt
  validation: data/conseqopt_manipulator/traj_crossvalidate.txt
  test: data/conseqopt_manipulator/traj_test.txt
  namespace: qf
train:
  budget: 3
  # The 17 ConSeqOpt features alone do not let a shared linear scorer identify
  # the statically best seeds (4 of them are constant over the library and cancel
  # in the centring); per-element weights on the environment's mean features
  # (the phi(x) model of eq. 16 added to eq. 15) do. Chosen on validation: with
  # it the level-1 validation loss is 0.074, without it 0.333 (hinge), against
  # the static list's 0.185.
  element_weights: true
  surrogates: [hinge, square]
  lambdas: [0.001, 0.01, 0.1, 1, 10, 100, 1000]
