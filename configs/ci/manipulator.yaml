# Case study B for CI: the same real data (it is small), a shorter lambda grid.
name: ci-manipulator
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
  lambdas: [0.01, 1, 100]
evaluate:
  bootstrap: 200
