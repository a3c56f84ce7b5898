apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - secret.yaml
  - grid-configmap.yaml
  - coordinator.yaml
  - workers.yaml
