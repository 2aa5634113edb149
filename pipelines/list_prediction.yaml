# The stage DAG every case study shares. Each entry runs the stage kind named by
# its key (or `uses:`); `needs` lists the entries whose artifacts it reads.
# `levels: train.budget` makes one instance per list level k = 1..B, level k
# also reading levels 1..k-1, so raising the budget reuses the levels computed.
description: CONSEQOPT list prediction (paper sections 2-4) over a domain
stages:
  sample: {}
  library:
    needs: [sample]
  costs:
    needs: [sample, library]
  features:
    needs: [sample, library]
  split:
    needs: [sample]
  train_level:
    needs: [costs, features, split]
    levels: train.budget
  evaluate:
    needs: [costs, split, train_level]
  report:
    needs: [evaluate, sample, library, costs, train_level]
