# crossloop batch on Kubernetes: an Indexed Job runs one shard per completion index and writes
# its JSON lines to a shared volume; the merge Job joins them into the report one run gives.
#
#   kubectl apply -f deploy/k8s-indexed-job.yaml        # the PVC and the shard Job
#   kubectl wait --for=condition=complete job/crossloop-shards --timeout=2h
#   kubectl apply -f deploy/k8s-indexed-job.yaml -l step=merge   (or: kubectl create -f with the merge document)
#
# Image: any image with the crossloop binary at /usr/local/bin/crossloop and the scenario files
# under /scenarios (build one FROM rust:1, `cargo install --path .`, COPY scenarios/library).
# Keep `completions` and the N of `--shard I/N` equal.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: crossloop-results
  labels: { app: crossloop }
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: crossloop-shards
  labels: { app: crossloop, step: shards }
spec:
  completionMode: Indexed
  completions: 3
  parallelism: 3
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: crossloop:latest
          command: ["/bin/sh", "-c"]
          # Exit 1 (an assertion failed) still wrote the records: only exit 2 (bad input) fails.
          args:
            - >-
              crossloop batch /scenarios --shard "${JOB_COMPLETION_INDEX}/3"
              --out "/results/shard-${JOB_COMPLETION_INDEX}.jsonl";
              s=$?; [ "$s" -le 1 ]
          resources:
            requests: { cpu: "1", memory: 512Mi }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: crossloop-results }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: crossloop-merge
  labels: { app: crossloop, step: merge }
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: crossloop:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              crossloop merge /results/shard-0.jsonl /results/shard-1.jsonl /results/shard-2.jsonl
              --out /results/results.jsonl --junit /results/junit.xml;
              s=$?; [ "$s" -le 1 ]
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim: { claimName: crossloop-results }
