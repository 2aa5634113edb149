# A small domain with planted structure (src/domains/synthetic): latent groups of
# environments with skewed frequencies, a specialist element per group, a
# generalist, and features that reveal the group with noise.
domain: synthetic
pipeline: list_prediction
seed: 7
sample:
  n_train: 300
  n_validation: 100
  n_test: 100
  n_groups: 4
library:
  n_elements: 8
features:
  kind: env
