# A Kubernetes Indexed Job: a seed sweep of one training configuration, one pod per seed (the
# navigation reward with ε-greedy exploration of Table II, seeds 0 to 4), each reading its index
# from JOB_COMPLETION_INDEX (deploy/run-seeds.sh) and writing /runs/nav/seed-K to one shared
# volume; a pod that is retried resumes its run from its last checkpoint:
#   kubectl apply -f deploy/k8s/train-seeds.yaml
#   kubectl wait --for=condition=complete job/vsn-train-seeds --timeout=4h
# The image must hold `vsn` on its PATH, this repository's configs/ at /vsn/configs and its
# deploy/ at /vsn/deploy.
apiVersion: batch/v1
kind: Job
metadata:
  name: vsn-train-seeds
spec:
  completionMode: Indexed
  completions: 5
  parallelism: 5
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: train
          image: vsn:latest
          command: ["/vsn/deploy/run-seeds.sh", "/vsn/configs/s5-cpu-navigation.toml", "0..5", "/runs/nav"]
          env:
            - name: VSN_SHARDS
              value: "5"
          resources:
            requests: { cpu: "2", memory: 2Gi }
          volumeMounts:
            - { name: runs, mountPath: /runs }
      volumes:
        - name: runs
          persistentVolumeClaim: { claimName: vsn-runs }
