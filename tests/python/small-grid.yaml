# A small grid for the downstream-reader test (tests/python/run.sh): 2 models x 2 pressures x
# 2 coatings x 13 inertial numbers = 104 points, well under a second.
name: readers-small
description: "Reader test: both mean-field models around the lubrication transition."
models: [meanfield, meanfield_ext]
grid:
  P_over_Pstar: [1.0e-6, 1.0e-5]
  b_tilde: [1.0, 5.0]
  delta_L: [0.9]
  I: {logspace: [-3, 0, 13]}
physics: {mu_dry: 0.5, mu_lub_inf: 0.05}
output: results/readers-small
