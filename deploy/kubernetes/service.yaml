# The service on a cluster: API replicas with no workers of their own, and worker
# processes, all sharing one PostgreSQL (the queue and the results). Any replica answers
# any request; workers claim jobs in chunks under leases, so a killed pod's work runs again
# elsewhere. The database URL comes from a Secret
# (kubectl create secret generic quadsim-db --from-literal=url=postgres://user:pass@host:5432/quadsim).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: quadsim-api
  labels:
    app.kubernetes.io/name: quadsim
    app.kubernetes.io/component: api
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: quadsim
      app.kubernetes.io/component: api
  template:
    metadata:
      labels:
        app.kubernetes.io/name: quadsim
        app.kubernetes.io/component: api
    spec:
      # serve drains for QUADSIM_DRAIN_TIMEOUT_S (20 s) after SIGTERM: give it the time.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
      containers:
        - name: api
          image: quadsim:latest
          args: ["--workers", "0"]
          env:
            - name: QUADSIM_ADDR
              value: "0.0.0.0:8080"
            - name: QUADSIM_LOG_FORMAT
              value: json
            - name: QUADSIM_DATABASE_URL
              valueFrom:
                secretKeyRef:
                  name: quadsim-db
                  key: url
          ports:
            - name: http
              containerPort: 8080
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir: {}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: quadsim-worker
  labels:
    app.kubernetes.io/name: quadsim
    app.kubernetes.io/component: worker
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: quadsim
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: quadsim
        app.kubernetes.io/component: worker
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
      containers:
        - name: worker
          image: quadsim:latest
          command: ["quadsim", "worker"]
          env:
            - name: QUADSIM_LOG_FORMAT
              value: json
            # One simulation thread per requested core.
            - name: QUADSIM_WORKERS
              value: "2"
            # Refreshed every 5 s while the worker's threads live and the database takes
            # a write; the liveness probe below reads it (a worker serves no HTTP).
            - name: QUADSIM_HEALTH_FILE
              value: /tmp/quadsim-health
            - name: QUADSIM_DATABASE_URL
              valueFrom:
                secretKeyRef:
                  name: quadsim-db
                  key: url
          livenessProbe:
            exec:
              command: ["quadsim", "healthcheck"]
            # The first refresh comes at start; the file may be up to 30 s old.
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 3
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
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir: {}
---
apiVersion: v1
kind: Service
metadata:
  name: quadsim
  labels:
    app.kubernetes.io/name: quadsim
spec:
  selector:
    app.kubernetes.io/name: quadsim
    app.kubernetes.io/component: api
  ports:
    - name: http
      port: 80
      targetPort: http
