# Envoy in front of seam-server replicas: one gRPC address for clients that cannot balance
# themselves, per-call round robin, active grpc.health.v1 checks, and retries that follow
# the client library's rule (client/client_lib/retry_policy.h).
#   envoy -c docker/envoy/envoy.yaml
#   seam-cli health --target ENVOY_HOST:8080
# Not run here (the project's machines have no Envoy); written against the v3 API
# (Envoy >= 1.21 for string_match in header matchers).
#
# Retries:
# - An Infer that PolicyClient marks idempotent (metadata "x-seam-idempotent: 1": it has a
#   seed or initial_noise, so any replica returns the same chunk) is retried on
#   UNAVAILABLE and on upstream resets (a replica that dies mid-call resets the stream, and
#   the call may have run), on another replica (previous_hosts).
# - Any other Infer is retried only when it provably never reached a replica:
#   connect-failure (no connection) and refused-stream (the replica refused the stream
#   unprocessed). A reset after sending returns UNAVAILABLE to the caller.
# - GetMetadata and the rest are read-only or fenced by the session table: retried like
#   idempotent Infer.
# - Behind Envoy, PolicyClient still retries too (attempts multiply); lower its
#   retry.max_retries (seam-cli --retries) if that matters.
# Sessions: a session lives in one replica's memory and round robin would send its calls
# anywhere (NOT_FOUND). Route session clients to one replica directly (see
# docker/k8s/seam-server.yaml, Service seam-server-sessions), not through this listener.
admin:
  address:
    socket_address: { address: 127.0.0.1, port_value: 9901 }

static_resources:
  listeners:
    - name: seam_grpc
      address:
        socket_address: { address: 0.0.0.0, port_value: 8080 }
      filter_chains:
        - filters:
            - name: envoy.filters.network.http_connection_manager
              typed_config:
                "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                stat_prefix: seam_grpc
                codec_type: HTTP2   # gRPC over cleartext HTTP/2 (prior knowledge)
                http2_protocol_options:
                  max_concurrent_streams: 1024
                stream_idle_timeout: 300s
                route_config:
                  name: seam
                  virtual_hosts:
                    - name: seam
                      domains: ["*"]
                      # Envoy buffers a request body for retries up to this size; larger
                      # requests pass but are never retried. 16 MiB = --max-message-mb 16.
                      per_request_buffer_limit_bytes: 16777216
                      routes:
                        - name: infer_idempotent
                          match:
                            path: /seam.v1.PolicyService/Infer
                            grpc: {}
                            headers:
                              - name: x-seam-idempotent
                                string_match: { exact: "1" }
                          route:
                            cluster: seam_replicas
                            timeout: 0s   # the caller's gRPC deadline (grpc-timeout) rules
                            max_stream_duration:
                              grpc_timeout_header_max: 0s
                            retry_policy:
                              retry_on: unavailable,reset,connect-failure,refused-stream
                              num_retries: 3
                              per_try_timeout: 15s   # pi05-small on 2 CPU cores: ~3 s a chunk
                              retry_back_off: { base_interval: 0.05s, max_interval: 1s }
                              retry_host_predicate:
                                - name: envoy.retry_host_predicates.previous_hosts
                                  typed_config:
                                    "@type": type.googleapis.com/envoy.extensions.retry.host.previous_hosts.v3.PreviousHostsPredicate
                              host_selection_retry_max_attempts: 5
                        - name: infer_other
                          match:
                            path: /seam.v1.PolicyService/Infer
                            grpc: {}
                          route:
                            cluster: seam_replicas
                            timeout: 0s
                            max_stream_duration:
                              grpc_timeout_header_max: 0s
                            retry_policy:
                              retry_on: connect-failure,refused-stream
                              num_retries: 3
                              per_try_timeout: 15s
                              retry_back_off: { base_interval: 0.05s, max_interval: 1s }
                              retry_host_predicate:
                                - name: envoy.retry_host_predicates.previous_hosts
                                  typed_config:
                                    "@type": type.googleapis.com/envoy.extensions.retry.host.previous_hosts.v3.PreviousHostsPredicate
                              host_selection_retry_max_attempts: 5
                        - name: everything_else   # GetMetadata, sessions, health, reflection
                          match:
                            prefix: /
                            grpc: {}
                          route:
                            cluster: seam_replicas
                            timeout: 0s
                            max_stream_duration:
                              grpc_timeout_header_max: 0s
                            retry_policy:
                              retry_on: unavailable,reset,connect-failure,refused-stream
                              num_retries: 3
                              per_try_timeout: 5s
                              retry_back_off: { base_interval: 0.05s, max_interval: 1s }
                              retry_host_predicate:
                                - name: envoy.retry_host_predicates.previous_hosts
                                  typed_config:
                                    "@type": type.googleapis.com/envoy.extensions.retry.host.previous_hosts.v3.PreviousHostsPredicate
                              host_selection_retry_max_attempts: 5
                http_filters:
                  - name: envoy.filters.http.router
                    typed_config:
                      "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router

  clusters:
    - name: seam_replicas
      # Every address the name resolves to is one endpoint: on Kubernetes the headless
      # Service of docker/k8s/seam-server.yaml (ready pods only); elsewhere list each
      # replica as its own lb_endpoint (e.g. seam-a:50051, seam-b:50051).
      type: STRICT_DNS
      dns_lookup_family: V4_ONLY
      dns_refresh_rate: 5s
      lb_policy: ROUND_ROBIN
      connect_timeout: 1s
      typed_extension_protocol_options:
        envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
          "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
          explicit_http_config:
            http2_protocol_options:
              max_concurrent_streams: 1024
      load_assignment:
        cluster_name: seam_replicas
        endpoints:
          - lb_endpoints:
              - endpoint:
                  address:
                    socket_address:
                      address: seam-server.default.svc.cluster.local
                      port_value: 50051
      # Active checks through grpc.health.v1 Check (service "" = the whole server):
      # NOT_SERVING while a replica loads, warms up or drains takes it out of rotation.
      health_checks:
        - timeout: 2s
          interval: 5s
          interval_jitter: 1s
          unhealthy_threshold: 2
          healthy_threshold: 1
          no_traffic_interval: 5s
          grpc_health_check:
            service_name: ""
      # A replica that stops answering (killed, partitioned) is ejected before the next
      # health check notices; gRPC errors that are answers (INVALID_ARGUMENT, ...) are not
      # failures of the host.
      outlier_detection:
        consecutive_local_origin_failure: 2
        split_external_local_origin_errors: true
        enforcing_consecutive_local_origin_failure: 100
        base_ejection_time: 10s
        max_ejection_percent: 50
      circuit_breakers:
        thresholds:
          - max_retries: 64   # concurrent retries across the cluster
