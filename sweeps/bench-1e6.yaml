# The orchestration benchmark: 10^6 mean-field points through `sweep submit`
# (scripts/bench-orchestration.sh; figures in docs/orchestration.md).
# 10 pressures x 10 coatings x 10 widths x 1000 inertial numbers.
name: bench-1e6
models: [meanfield]
grid:
  P_over_Pstar: {logspace: [-8, -2, 10]}
  b_tilde: {linspace: [0.5, 10, 10]}
  delta_L: {linspace: [0.3, 2.0, 10]}
  I: {logspace: [-5, 0, 1000]}
output: results/bench-1e6
