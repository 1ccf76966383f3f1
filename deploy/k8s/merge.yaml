# Merges the shards of deploy/k8s/record-shards.yaml into one run and verifies it.
apiVersion: batch/v1
kind: Job
metadata:
  name: vsn-merge
spec:
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: vsn:latest
          command: ["sh", "-c", "vsn merge /runs/s3-seed7-shard-* --out /runs/s3-seed7 && vsn verify /runs/s3-seed7"]
          volumeMounts:
            - { name: runs, mountPath: /runs }
      volumes:
        - name: runs
          persistentVolumeClaim: { claimName: vsn-runs }
