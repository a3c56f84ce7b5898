# The coordinator: one replica (it owns the queue and writes the part files), its results on a
# persistent volume, so a rescheduled pod reconciles with them and resumes.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: sweep-results
  labels:
    app.kubernetes.io/name: sweep
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests:
      storage: 10Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: sweep-coordinator
  labels:
    app.kubernetes.io/name: sweep
    app.kubernetes.io/component: coordinator
spec:
  replicas: 1
  # Never two coordinators on one results volume: stop the old pod before starting the new.
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: sweep
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: sweep
        app.kubernetes.io/component: coordinator
    spec:
      terminationGracePeriodSeconds: 60
      containers:
        - name: coordinator
          image: sweep:latest
          imagePullPolicy: IfNotPresent
          args:
            - coordinator
            - --listen=0.0.0.0:50051
            - --token-file=/var/run/sweep/token
            - --submit=/etc/sweep/grid.yaml
            - --out=/results/quickstart
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
          readinessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: grpc
            initialDelaySeconds: 30
            periodSeconds: 20
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
          volumeMounts:
            - name: token
              mountPath: /var/run/sweep
              readOnly: true
            - name: grid
              mountPath: /etc/sweep
              readOnly: true
            - name: results
              mountPath: /results
      volumes:
        - name: token
          secret:
            secretName: sweep-token
            defaultMode: 0400
        - name: grid
          configMap:
            name: sweep-grid
        - name: results
          persistentVolumeClaim:
            claimName: sweep-results
---
apiVersion: v1
kind: Service
metadata:
  name: sweep-coordinator
  labels:
    app.kubernetes.io/name: sweep
spec:
  selector:
    app.kubernetes.io/name: sweep
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
