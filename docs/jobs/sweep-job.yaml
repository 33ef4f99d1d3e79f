apiVersion: batch/v1
kind: Job
metadata:
  name: rafsim-sweep
spec:
  completions: 8
  parallelism: 8
  completionMode: Indexed
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: rafsim
          image: rafsim:latest          # an image with the rafsim binary and the repository
          workingDir: /rafsim
          env:
            - name: RAFSIM_SHARD_COUNT  # Kubernetes passes the index, not the count
              value: "8"
          command: ["sh", "-c"]
          args:
            - rafsim match levels/scenarios/round3_analytic.ron --seeds 1..50
              --localizer analytic-ekf,ml2-ekf --csv /out/shard-$JOB_COMPLETION_INDEX.csv
          resources:
            requests: { cpu: "2" }
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: rafsim-out }
