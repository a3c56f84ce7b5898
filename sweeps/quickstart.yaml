# The README's first sweep: both mean-field models over the paper's four axes.
# 2 models x 5 pressures x 3 coatings x 3 transition widths x 41 inertial numbers = 3690 points,
# a few seconds on a laptop:
#   cargo run --release -p sweep-cli -- submit sweeps/quickstart.yaml
name: quickstart
description: Mean-field and extended mean-field flow curves around the lubrication transition.
models: [meanfield, meanfield_ext]
grid:
  P_over_Pstar: {logspace: [-7, -3, 5]}   # P/P*, eq. (10): 1e-7 ... 1e-3
  b_tilde: [1.0, 3.5, 5.0]                # b/B, eq. (4)
  delta_L: [0.5, 0.9, 1.5]                # width of the transition, eq. (8)
  I: {logspace: [-4, 0, 41]}              # inertial number, eq. (2)
physics: {mu_dry: 0.5, mu_lub_inf: 0.05}  # the paper's model values (Section 6)
output: results/quickstart
