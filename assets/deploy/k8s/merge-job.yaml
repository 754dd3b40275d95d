# Joins the shards written by sweep-job.yaml (apply it once that Job completed).
apiVersion: batch/v1
kind: Job
metadata:
  name: incise-sweep-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: incise:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              incise sweep-merge /sweeps/cut/shard-0 /sweeps/cut/shard-1 /sweeps/cut/shard-2
              /sweeps/cut/shard-3 /sweeps/cut/shard-4 /sweeps/cut/shard-5
              --out /sweeps/cut/sweep --force
          volumeMounts:
            - {name: sweeps, mountPath: /sweeps}
      volumes:
        - name: sweeps
          persistentVolumeClaim: {claimName: incise-sweeps}
