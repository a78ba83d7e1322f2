# Joins the shards of eval-indexed-job.yaml once it has completed
# (`kubectl wait --for=condition=complete job/l2m-eval-upper-bound`, then
# `kubectl apply -f deploy/k8s/merge-job.yaml`).
apiVersion: batch/v1
kind: Job
metadata:
  name: l2m-merge-upper-bound
spec:
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: l2m:latest
          command: ["/bin/bash", "-c", "l2m merge /results/eval-upper-bound /results/eval-upper-bound/shard-*"]
          volumeMounts:
            - {name: results, mountPath: /results}
      volumes:
        - name: results
          persistentVolumeClaim: {claimName: l2m-results}
