# lamplight lightmap bake on Kubernetes: an Indexed Job bakes one share per pod into a
# shared volume, and a merge Job joins them once every share is done.
#
#   kubectl apply -f deploy/k8s/bake-job.yaml
#   kubectl wait --for=condition=complete job/lamplight-bake-merge --timeout=24h
#   kubectl logs job/lamplight-bake-merge -c wait-for-shares   # bake-status, as it goes
#
# Before: build an image with the `lamplight` binary on PATH (set `image:` below) and
# put the scene on the volume at /bake/scene/ (e.g. `kubectl cp` into a pod that mounts
# it). Pod I runs `lamplight bake --tile auto`: its share is JOB_COMPLETION_INDEX, the
# count LAMPLIGHT_BAKE_SHARES, which must equal `completions`. A failed index is retried
# alone (backoffLimitPerIndex); a share already finished prints "up to date" at once,
# so deleting and re-applying the bake Job re-runs only what is missing. Every pod must
# get the same scene and flags: the merge refuses shares of other inputs or settings.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: lamplight-bake
spec:
  accessModes: [ReadWriteMany]        # every pod writes its share to the same volume
  resources:
    requests:
      storage: 20Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: lamplight-bake
spec:
  completionMode: Indexed
  completions: 4                      # the number of shares ...
  parallelism: 4
  backoffLimitPerIndex: 2             # Kubernetes >= 1.29; a failed share retries alone
  maxFailedIndexes: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: bake
          image: registry.example.com/lamplight:latest
          command:
            - lamplight
            - bake
            - /bake/scene/scene.gltf
            - --out
            - /bake/out
            - --tile
            - auto
            - --quiet
            # the same flags for every pod, e.g. --samples 256 --bounces 2
          env:
            - name: LAMPLIGHT_BAKE_SHARES
              value: "4"                # ... and here the same number
            - name: RAYON_NUM_THREADS
              valueFrom:
                resourceFieldRef:
                  resource: limits.cpu
          resources:
            requests: { cpu: "4", memory: 4Gi }
            limits: { cpu: "4", memory: 8Gi }
          volumeMounts:
            - { name: bake, mountPath: /bake }
      volumes:
        - name: bake
          persistentVolumeClaim: { claimName: lamplight-bake }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: lamplight-bake-merge
spec:
  backoffLimit: 2
  activeDeadlineSeconds: 86400
  template:
    spec:
      restartPolicy: Never
      initContainers:
        # Kubernetes has no "after that Job succeeded": wait until bake-status says
        # every share is done (it prints done / missing / stale and an ETA each time).
        - name: wait-for-shares
          image: registry.example.com/lamplight:latest
          command:
            - sh
            - -c
            - until lamplight bake-status /bake/out --scene /bake/scene/scene.gltf --check; do sleep 30; done
          volumeMounts:
            - { name: bake, mountPath: /bake }
      containers:
        - name: merge
          image: registry.example.com/lamplight:latest
          command: [lamplight, bake-merge, /bake/scene/scene.gltf, --out, /bake/out]
          resources:
            requests: { cpu: "2", memory: 4Gi }
          volumeMounts:
            - { name: bake, mountPath: /bake }
      volumes:
        - name: bake
          persistentVolumeClaim: { claimName: lamplight-bake }
