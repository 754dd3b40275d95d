# A sweep on Kubernetes: an Indexed Job runs one shard per completion index (the pod's
# JOB_COMPLETION_INDEX is the shard index that `--shard 6` reads), all writing to one shared
# volume; the merge Job joins them. Edit the image, the claim and the sweep's arguments,
# then apply the sweep Job, wait for it and apply the merge Job:
#   kubectl apply -f assets/deploy/k8s/sweep-job.yaml
#   kubectl wait --for=condition=complete job/incise-sweep --timeout=24h
#   kubectl apply -f assets/deploy/k8s/merge-job.yaml
# The image is built from assets/deploy/Dockerfile. completions must equal the --shard count.
apiVersion: batch/v1
kind: Job
metadata:
  name: incise-sweep
spec:
  completionMode: Indexed
  completions: 6
  parallelism: 6
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: incise:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              incise sweep --file /opt/incise/assets/sweeps/cut-accuracy.yaml --shard 6
              --out /sweeps/cut/shard-$JOB_COMPLETION_INDEX --force --quiet
          resources:
            requests: {cpu: "2", memory: 8Gi}
          volumeMounts:
            - {name: sweeps, mountPath: /sweeps}
      volumes:
        - name: sweeps
          persistentVolumeClaim: {claimName: incise-sweeps}
