# A Kubernetes Indexed Job: one pod per shard of one recording (4 shards of paper-s3, seed 7),
# each reading its index from JOB_COMPLETION_INDEX (deploy/run-shard.sh), all writing to one
# shared volume; then the merge Job below combines and verifies them:
#   kubectl apply -f deploy/k8s/record-shards.yaml
#   kubectl wait --for=condition=complete job/vsn-record-shards --timeout=2h
#   kubectl apply -f deploy/k8s/merge.yaml
# The image must hold `vsn` on its PATH and this repository's deploy/ at /vsn/deploy.
apiVersion: batch/v1
kind: Job
metadata:
  name: vsn-record-shards
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: record
          image: vsn:latest
          command: ["/vsn/deploy/run-shard.sh", "/runs/s3-seed7-shard", "--testset", "paper-s3", "--seed", "7", "--observe", "80x60"]
          env:
            - name: VSN_SHARDS
              value: "4"
          resources:
            requests: { cpu: "2", memory: 2Gi }
          volumeMounts:
            - { name: runs, mountPath: /runs }
      volumes:
        - name: runs
          persistentVolumeClaim: { claimName: vsn-runs }
