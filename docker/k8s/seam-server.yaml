# SEAM Server on Kubernetes: N stateless replicas of the CPU image (docker/Dockerfile),
# discovered by clients through a headless Service and balanced client-side.
#   kubectl apply -f docker/k8s/seam-server.yaml
#   seam-cli health --target dns:///seam-server.default.svc.cluster.local:50051
# Not applied here (the project's machines have no cluster); see the README section
# "Scale-out: replicas, Envoy, Kubernetes" for what each piece is for.
#
# - Stateless requests (previous_tail + seed) need no affinity: any ready pod answers and a
#   seeded request lost with a pod is retried on another (client/client_lib/retry_policy.h).
# - Session mode needs affinity: a session lives in one pod's memory. Session clients use
#   the ClusterIP Service "seam-server-sessions" below (one connection, so one pod, per
#   client) or one pod's address, never the round-robin target; when that pod goes away the
#   session is gone (NOT_FOUND) and the robot starts a new one.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: seam-server
  labels:
    app.kubernetes.io/name: seam-server
spec:
  replicas: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: seam-server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0   # a new pod must be SERVING before an old one drains
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: seam-server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
    spec:
      # SIGTERM: health NOT_SERVING at once, new calls UNAVAILABLE, in-flight calls get
      # --drain-ms; the grace period covers preStop + drain with room to spare.
      terminationGracePeriodSeconds: 30
      affinity:
        podAntiAffinity:  # spread replicas over nodes, or one node loss takes them all
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                topologyKey: kubernetes.io/hostname
                labelSelector:
                  matchLabels:
                    app.kubernetes.io/name: seam-server
      containers:
        - name: seam-server
          image: seam-server:cpu   # docker build -f docker/Dockerfile -t seam-server:cpu .
          command: ["seam-server"]
          # --listen must bind every interface (0.0.0.0:PORT): on 127.0.0.1 the pod would
          # accept nothing from other pods, and the kubelet's probes, which dial the pod IP,
          # would fail too. seam-server's default is 0.0.0.0:50051; it is spelled out here.
          args:
            - --listen=0.0.0.0:50051
            - --metrics=0.0.0.0:9464
            - --model=/opt/seam/models/pi05-small
            - --workers=1
            - --queue=64
            - --threads=1
            - --blas-threads=2      # = the CPU request; 0 would count the node's cores
            - --drain-ms=10000
            - --log-format=json
          env:
            - name: OMP_NUM_THREADS
              value: "1"
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9464
              protocol: TCP
          resources:
            # pi05-small on CPU: ~0.6 GB of fp32 weights plus activations and the session
            # table; one worker keeps 2 cores busy (OpenBLAS). Size up for pi05 or GPUs.
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              cpu: "2"
              memory: 4Gi
          # All three probes ask grpc.health.v1 (Kubernetes' native gRPC probe, GA in 1.27;
          # service "" = the whole server). seam-server reports NOT_SERVING while it loads
          # and warms up the bundle and again while it drains.
          startupProbe:      # loading + warm-up: up to 5 minutes before liveness starts
            grpc:
              port: 50051
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe:    # not ready = out of the Service's endpoints and DNS
            grpc:
              port: 50051
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 1
            successThreshold: 1
          livenessProbe:     # 30 s of failures; a drain (--drain-ms 10 s) stays well inside
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          lifecycle:
            preStop:         # let endpoints, DNS and Envoy drop the pod before SIGTERM
              exec:
                command: ["sleep", "5"]
---
# Headless: DNS returns every ready pod's IP, so a gRPC client with one "dns:///" target
# and round_robin (PolicyClient always selects it) balances per call, with client-side
# health checking on each pod. publishNotReadyAddresses stays false: pods that are
# loading or draining are not in DNS. Envoy's STRICT_DNS cluster reads the same name.
apiVersion: v1
kind: Service
metadata:
  name: seam-server
  labels:
    app.kubernetes.io/name: seam-server
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: seam-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
---
# For session mode: a virtual IP balances per connection (kube-proxy), so one client's
# HTTP/2 connection, and every session call on it, stays on one pod; ClientIP affinity
# keeps a reconnect there too while the pod lives.
apiVersion: v1
kind: Service
metadata:
  name: seam-server-sessions
  labels:
    app.kubernetes.io/name: seam-server
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: seam-server
  sessionAffinity: ClientIP
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
---
# Voluntary disruptions (node drains, upgrades) leave at least one replica serving.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: seam-server
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: seam-server
