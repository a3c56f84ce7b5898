# Workers as an Indexed Job: N pods (each gets JOB_COMPLETION_INDEX and a pod name ending in
# its index, which the worker reports as its hostname), each `sweep worker` against the
# coordinator's Service.
# A worker exits 0 when the coordinator says every sweep is finished. A worker pod that is
# evicted or preempted (DisruptionTarget) is not counted against the index's retries: its
# lease expires and the coordinator re-queues its points ("worker lost" is not "point failed").
apiVersion: batch/v1
kind: Job
metadata:
  name: sweep-workers
  labels:
    app.kubernetes.io/name: sweep
    app.kubernetes.io/component: worker
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 3
  maxFailedIndexes: 4
  podFailurePolicy:
    rules:
      - action: Ignore
        onPodConditions:
          - type: DisruptionTarget
  template:
    metadata:
      labels:
        app.kubernetes.io/name: sweep
        app.kubernetes.io/component: worker
    spec:
      restartPolicy: Never
      terminationGracePeriodSeconds: 30
      containers:
        - name: worker
          image: sweep:latest
          imagePullPolicy: IfNotPresent
          args:
            - worker
            - --coordinator=http://sweep-coordinator:50051
            - --token-file=/var/run/sweep/token
            - --patience-s=300
            # As many slots as the CPUs requested below.
            - --slots=2
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 2Gi
          volumeMounts:
            - name: token
              mountPath: /var/run/sweep
              readOnly: true
      volumes:
        - name: token
          secret:
            secretName: sweep-token
            defaultMode: 0400
