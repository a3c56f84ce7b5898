# Paper Fig. 8(a)-(b): extended mean-field (Appendix A, eqs. S1-S3) at b/B = 5, Delta L = 0.9, P/P* varied.
# Run: sweep submit sweeps/fig8-pressure.yaml && sweep atlas results/fig8
name: fig8-pressure
description: "Paper Fig. 8(a)-(b): extended mean-field (Appendix A, eqs. S1-S3) at b/B = 5, Delta L = 0.9, P/P* varied."
models: [meanfield_ext]
grid:
  P_over_Pstar: [1.0e-7, 1.0e-6, 1.0e-5, 1.0e-4, 1.0e-3]   # explicit, so 1e-5 is bit-identical to the other families
  b_tilde: [5.0]
  delta_L: [0.9]
  I: {logspace: [-4, 0, 81]}   # inertial number, 81 log-spaced values
physics: {mu_dry: 0.5, mu_lub_inf: 0.05}   # the paper's model values (Section 6)
output: results/fig8
