# The shared token every call to the coordinator carries (it listens beyond loopback).
# Replace the value, or create it with:
#   kubectl create secret generic sweep-token --from-literal=token="$(openssl rand -hex 32)"
apiVersion: v1
kind: Secret
metadata:
  name: sweep-token
  labels:
    app.kubernetes.io/name: sweep
type: Opaque
stringData:
  token: change-me-to-a-long-random-string
