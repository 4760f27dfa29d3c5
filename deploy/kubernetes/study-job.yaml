# A study run in shards on a cluster, no server: an Indexed Job whose pod K runs
# `quadsim batch STUDY --shard K/N` and writes its part of the metrics table to a shared
# volume; `quadsim batch merge` then makes the summary (see README, "Shards").
# N is `completions`; `parallelism` is how many pods run at once. The study document
# comes from the ConfigMap below (kubectl create configmap quadsim-study --from-file=study.json).
apiVersion: batch/v1
kind: Job
metadata:
  name: quadsim-study
  labels:
    app.kubernetes.io/name: quadsim
    app.kubernetes.io/component: study
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  # A shard is deterministic: a retried pod writes the same part again.
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: quadsim
        app.kubernetes.io/component: study
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        fsGroup: 65532
      containers:
        - name: shard
          image: quadsim:latest
          command: ["/bin/sh", "-c"]
          # JOB_COMPLETION_INDEX is set by Kubernetes in an Indexed Job (0 to N − 1).
          args:
            - >-
              quadsim batch /study/study.json
              --shard "${JOB_COMPLETION_INDEX}/8"
              --workers 2
              --metrics "/parts/part-${JOB_COMPLETION_INDEX}.parquet"
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: study
              mountPath: /study
              readOnly: true
            - name: parts
              mountPath: /parts
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: study
          configMap:
            name: quadsim-study
        - name: parts
          persistentVolumeClaim:
            claimName: quadsim-parts
        - name: tmp
          emptyDir: {}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: quadsim-parts
  labels:
    app.kubernetes.io/name: quadsim
spec:
  # Every pod writes its own file: a volume many nodes can mount.
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 5Gi
