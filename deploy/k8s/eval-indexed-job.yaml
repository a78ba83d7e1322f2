# An `l2m eval` run as a Kubernetes Indexed Job: pod i of `completions`
# runs shard i (run-shard.sh maps JOB_COMPLETION_INDEX to --shard i/n; keep
# L2M_SHARDS equal to completions). A failed index is retried alone and
# resumes from its records. When every index has succeeded, merge-job.yaml
# joins the shards. The results volume must be shared by all pods
# (ReadWriteMany). The image is built by deploy/k8s/Dockerfile.
#
# The `command` and `args` lines stay one JSON-style list each: the repository's
# tests read them and check that they parse as l2m arguments.
apiVersion: batch/v1
kind: Job
metadata:
  name: l2m-eval-upper-bound
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: eval
          image: l2m:latest
          env:
            - name: L2M_SHARDS
              value: "8"
            - name: L2M_THREADS
              value: "2"
          command: ["/opt/l2m/deploy/k8s/run-shard.sh", "/results/eval-upper-bound"]
          args: ["--policy", "upper-bound", "--limit", "220"]
          resources:
            requests: {cpu: "2", memory: 4Gi}
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: l2m-results}
