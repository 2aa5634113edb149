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
  lambdas: [0.01, 1, 100]
evaluate:
  bootstrap: 200
