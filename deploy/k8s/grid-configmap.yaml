# The grid the coordinator runs. Replace with your own, or:
#   kubectl create configmap sweep-grid --from-file=grid.yaml=sweeps/quickstart.yaml
apiVersion: v1
kind: ConfigMap
metadata:
  name: sweep-grid
  labels:
    app.kubernetes.io/name: sweep
data:
  grid.yaml: |
    name: quickstart
    models: [meanfield, meanfield_ext]
    grid:
      P_over_Pstar: {logspace: [-7, -3, 5]}
      b_tilde: [1.0, 3.5, 5.0]
      delta_L: [0.5, 0.9, 1.5]
      I: {logspace: [-4, 0, 41]}
    physics: {mu_dry: 0.5, mu_lub_inf: 0.05}
    output: /results/quickstart
