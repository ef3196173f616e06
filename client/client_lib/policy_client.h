// PolicyClient: a seam.v1.PolicyService client with deadlines, retries on UNAVAILABLE for
// calls that are safe to repeat, round-robin over replicas and client-side health checking.
//
// Contract
// - Every call carries a deadline: the call's own, or options.default_deadline. The
//   deadline covers the whole call, retries and backoff included.
// - A call that fails with UNAVAILABLE is retried up to retry.max_retries times with
//   exponential backoff and jitter (retry_policy.h), as long as the next attempt can start
//   before the deadline, if it is safe to repeat: GetMetadata(For), StartSession, EndSession,
//   and an Infer request that is idempotent, i.e. carries a seed or initial_noise
//   (IsIdempotentInfer). No other code is retried. Errors come back as seam::Status with
//   gRPC's code and message unchanged (grpc_status.h); after retries the message says how
//   many attempts were made, and an UNAVAILABLE Infer that was not retried because it had
//   no explicit noise says so.
// - Failover: a replica that dies mid-call fails its calls in flight with UNAVAILABLE
//   although they may have run. An idempotent stateless Infer (seed + previous_tail) is
//   sent again, and round_robin gives the retry to a replica that is still connected, so
//   it gets the same chunk there. A session lives on one replica: after that replica dies
//   its requests fail NOT_FOUND (not retried) and the caller starts a new session.
//   Infer without explicit noise is left to the caller (it may have run). retry_policy.h
//   has the reasoning; counters() counts the retries. Each attempt of an idempotent Infer
//   carries the metadata kIdempotentMetadataKey = "1" for proxies (docker/envoy/).
// - Replicas: see channel_config.h. Several targets form one channel balanced by gRPC's
//   round_robin policy; with health checking on, replicas whose grpc.health.v1 status is
//   not SERVING get no calls. When no replica is SERVING, calls fail UNAVAILABLE (and are
//   retried as above); `wait_for_ready` makes them wait for one instead, up to the
//   deadline. Session calls need one replica: round_robin would send a session's calls to
//   any replica (NOT_FOUND), so a session client uses one target.
// - Access control: options.tls makes every channel TLS (mutual TLS with a client
//   certificate), and options.auth_token is sent as "authorization: Bearer <token>" on
//   every PolicyService attempt (not on health probes, which seam-server leaves open). A
//   client certificate without its key, or certificates with tls off, is INVALID_ARGUMENT.
// - Message size: send and receive limits are max_message_bytes (default 16 MiB; gRPC's
//   own receive default of 4 MiB is too small for several raw camera images).
// - CheckHealth asks each configured target directly, on a separate channel without
//   client-side health checking, so it can see NOT_SERVING rather than only "no replica".
// Thread-safety: all methods are safe to call concurrently from any thread; counters() is
// a snapshot of atomics (each total exact, the four not read at one instant).
// Blocking: GetMetadata(For), Infer, StartSession, EndSession, CheckHealth and CheckTargets block
// until done or the deadline. InferAsync returns at once; `done` runs exactly once, on a
// gRPC thread (keep it short and do not block in it). In-flight async calls keep what they
// need alive, so the client may be destroyed before they complete.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include <grpcpp/channel.h>

#include "client/client_lib/model_selector.h"
#include "client/client_lib/retry_policy.h"
#include "seam/v1/policy.grpc.pb.h"
#include "seam/v1/policy.pb.h"
#include "common/status.h"

namespace seam {

struct PolicyClientOptions {
  // "host:port" each; one may instead be any gRPC target URI (see channel_config.h).
  std::vector<std::string> targets;
  std::chrono::milliseconds default_deadline{10000};
  RetryOptions retry;
  int max_message_bytes = 16 * 1024 * 1024;
  // Client-side health checking through grpc.health.v1 Watch (the server's default health
  // service). Off only for servers without a health service.
  bool health_checking = true;
  std::string health_service_name;  // "" = the server as a whole
  // Wait for a SERVING replica (up to the deadline) instead of failing fast with
  // UNAVAILABLE while none is.
  bool wait_for_ready = false;
  // Transport security: with `tls`, the channel is TLS, verified against tls_root_certs
  // (PEM contents; empty = the system's roots), presenting tls_client_cert/tls_client_key
  // (PEM contents; both or neither) for mutual TLS.
  bool tls = false;
  std::string tls_root_certs;
  std::string tls_client_cert;
  std::string tls_client_key;
  // Sent as "authorization: Bearer <auth_token>" on every PolicyService call; "" = none.
  std::string auth_token;
};

// Totals since the client was created, over every method. attempts − calls is the
// number of retries.
struct PolicyClientCounters {
  uint64_t calls = 0;          // calls finished, whatever the outcome
  uint64_t attempts = 0;       // RPC attempts made (a call's first, and each retry)
  uint64_t retried_calls = 0;  // calls that made more than one attempt (failovers included)
  // Infer calls that failed UNAVAILABLE and were not retried because they carried no
  // explicit noise (they may have run).
  uint64_t unretried_unavailable = 0;
};

enum class HealthState { kUnknown, kServing, kNotServing, kServiceUnknown };

// "SERVING", "NOT_SERVING", "UNKNOWN", "SERVICE_UNKNOWN", as grpc.health.v1 spells them.
std::string_view HealthStateName(HealthState state);

struct TargetHealth {
  std::string target;
  Status rpc_status;  // OK when the health RPC itself succeeded
  HealthState state = HealthState::kUnknown;
};

class PolicyClient {
 public:
  using InferCallback = std::function<void(Result<seam::v1::InferResponse>)>;

  // INVALID_ARGUMENT for bad options (no targets, a malformed target among several, a
  // non-positive deadline or message size, bad retry options). Does not connect: gRPC
  // connects lazily, on the first call.
  static Result<std::unique_ptr<PolicyClient>> Create(const PolicyClientOptions& options);

  ~PolicyClient();
  PolicyClient(const PolicyClient&) = delete;
  PolicyClient& operator=(const PolicyClient&) = delete;

  // The default model's newest ready version (what GetMetadataFor({}) describes).
  Result<seam::v1::ModelMetadata> GetMetadata(std::optional<std::chrono::milliseconds> deadline = {});
  // The metadata of the model and version `model` selects (model_selector.h); an invalid
  // selector is INVALID_ARGUMENT before any call. A name, version or label the server
  // does not serve comes back as its NOT_FOUND. A separate name rather than an overload,
  // so that an existing GetMetadata({}) stays unambiguous.
  Result<seam::v1::ModelMetadata> GetMetadataFor(const ModelSelector& model,
                                                 std::optional<std::chrono::milliseconds> deadline = {});

  Result<seam::v1::InferResponse> Infer(const seam::v1::InferRequest& request,
                                        std::optional<std::chrono::milliseconds> deadline = {});

  // Infer through gRPC's callback API; retries run on gRPC alarms, never blocking a thread.
  void InferAsync(seam::v1::InferRequest request, InferCallback done,
                  std::optional<std::chrono::milliseconds> deadline = {});

  // `session_id` empty: the server draws one.
  Result<seam::v1::StartSessionResponse> StartSession(const std::string& session_id = "",
                                                      std::optional<std::chrono::milliseconds> deadline = {});
  Status EndSession(const std::string& session_id, std::optional<std::chrono::milliseconds> deadline = {});

  // True when at least one target reports SERVING; false when every target that answered
  // reports otherwise; the first RPC error when no target answered.
  Result<bool> CheckHealth(std::optional<std::chrono::milliseconds> deadline = {});
  // Each configured target's health, asked in order.
  std::vector<TargetHealth> CheckTargets(std::optional<std::chrono::milliseconds> deadline = {});

  PolicyClientCounters counters() const;

  const PolicyClientOptions& options() const { return options_; }
  // The gRPC target the balanced channel was built from (e.g. "ipv4:a:1,b:2").
  const std::string& channel_target() const { return channel_target_; }
  const std::shared_ptr<grpc::Channel>& channel() const { return channel_; }

 private:
  struct AsyncInferCall;
  struct Counters;  // atomics, shared with in-flight async calls

  PolicyClient(PolicyClientOptions options, std::string channel_target, std::vector<std::string> probe_targets,
               std::shared_ptr<grpc::Channel> channel);

  std::chrono::system_clock::time_point DeadlineFrom(std::optional<std::chrono::milliseconds> deadline) const;
  uint64_t NextJitterSeed();
  std::shared_ptr<grpc::Channel> ProbeChannel(size_t index);

  // Runs `attempt` (one RPC on a fresh context) with the retry policy, up to `deadline`.
  // `repeatable`: whether the call is safe to send again after an UNAVAILABLE attempt
  // that may have run (retry_policy.h).
  template <typename Response, typename Attempt>
  Result<Response> CallWithRetries(const char* method, bool repeatable, std::chrono::system_clock::time_point deadline,
                                   Attempt attempt);

  const PolicyClientOptions options_;
  const std::string channel_target_;
  const std::vector<std::string> probe_targets_;
  std::shared_ptr<grpc::Channel> channel_;
  std::shared_ptr<seam::v1::PolicyService::Stub> stub_;
  std::shared_ptr<Counters> counters_;

  std::mutex mutex_;
  std::mt19937_64 jitter_rng_;                                  // guarded by mutex_
  std::vector<std::shared_ptr<grpc::Channel>> probe_channels_;  // guarded by mutex_, lazy
};

}  // namespace seam
