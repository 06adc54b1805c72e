# A Kubernetes Indexed Job over a crescendo tile plan: the pod of completion
# index I renders task I. The plan folder lives on a volume every pod mounts
# (ReadWriteMany), with the scene beside it:
#
#   crescendo plan /farm/scene.nff --tiles 32 --out-dir /farm/plan  # where /farm is mounted
#   kubectl apply -f crescendo-tiles.yaml                            # completions = the plan's tasks
#   crescendo merge /farm/plan -o frame.png --watch
#
# completions is the plan's task count, parallelism the pods that run at once:
# with more tiles than pods, the Job starts the next index as a pod finishes,
# so pods that drew cheaper tiles take more and all finish close together.
#
# A pod that is evicted or fails runs again (backoffLimitPerIndex) and resumes
# from its checkpoint: on SIGTERM crescendo saves one within the grace period.
apiVersion: batch/v1
kind: Job
metadata:
  name: crescendo-tiles
  labels:
    app.kubernetes.io/name: crescendo
spec:
  completionMode: Indexed
  completions: 32
  parallelism: 8
  backoffLimitPerIndex: 3
  maxFailedIndexes: 2
  template:
    metadata:
      labels:
        app.kubernetes.io/name: crescendo
    spec:
      restartPolicy: Never
      terminationGracePeriodSeconds: 120
      containers:
        - name: render
          # Built from deploy/kubernetes/Dockerfile and pushed where the cluster pulls from.
          image: crescendo:latest
          command: ["sh", "-c"]
          args:
            - exec crescendo render --plan /farm/plan --tile "$JOB_COMPLETION_INDEX" --threads 2
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              memory: 8Gi
          volumeMounts:
            - name: farm
              mountPath: /farm
      volumes:
        - name: farm
          persistentVolumeClaim:
            claimName: crescendo-farm
