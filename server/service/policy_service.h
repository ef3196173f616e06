// PolicyService: the seam.v1.PolicyService implementation on gRPC's callback API.
//
// Contract
// - Handlers never block on the model. Infer validates the request, resolves the
//   session (ABORTED / NOT_FOUND / FAILED_PRECONDITION at once), and hands a task to the
//   bounded BatchScheduler; a full queue answers RESOURCE_EXHAUSTED immediately, saying
//   so. Worker threads take batches (up to max_batch_size requests, after at most
//   max_queue_delay), run them through the engine as one batch, and finish each call.
// - Dynamic batching keeps per-request state: each row has its own method, tail, seed
//   and deadline, and gets what it would alone (policy_engine.h). Requests whose
//   deadline passed in the queue are answered DEADLINE_EXCEEDED before any compute.
// - Until the workers run and a version is READY (SetEngine, or StartWorkers and a loader
//   filling models()), and again after BeginDrain, Infer answers UNAVAILABLE so clients
//   retry elsewhere; GetMetadata and sessions answer UNAVAILABLE before then.
// - The deadline and cancellation are checked before the work starts and around the
//   prefix pass and the loop; a call whose deadline passed is answered DEADLINE_EXCEEDED
//   and never with a late result.
// - A session lease is released before the reply is sent, so a robot's next request
//   can never see its own previous one as still in flight.
// - GuidanceReport: requested / applied method and, when they differ, why (no tail, a
//   fresh session, a fully executed chunk, λ = 0); for BID, applied = BID and
//   skipped_reason says the forward contrast was skipped (no weak model). The parameters
//   the applied method used (λ, M, dims, β, schedule, d, n, chosen_candidate) are filled;
//   the others are 0 / empty. Metrics use the requested method's name as their label.
// - Model selection (docs/model-repository.md): InferRequest and GetMetadataRequest may
//   name model_name, model_version or version_label; the service routes through its
//   ServedModels table (served_models.h says what each refusal is). A session's request
//   that names none goes to the version of the session's last chunk, and is
//   FAILED_PRECONDITION naming it once that version is no longer served; one that names a
//   version moves the session there, its tail re-expressed in the new version's action
//   stats (FAILED_PRECONDITION when the action dims differ). Replies carry model_name and
//   model_version. A server started with --model serves its bundle's name as version 1.
// - A batch may mix versions: each version's rows run through its own engine, in turn.
//   A request holds its version until it is answered, so unloading one never fails it.
// - GetMetadata describes the selected version and lists every model and version with
//   its state (ModelMetadata.models).
// - GetMetadata lists every method (baseline, seam, rtc, rtc-nojac, bid) with the
//   server's defaults for it.
// - inference_delay in session mode must not exceed the session's unexecuted rows
//   (INVALID_ARGUMENT), checked when the session is resolved.
// - Every method is registered raw and parses its own request (raw_unary_call.h), after
//   the bearer token is checked: bytes that are not the method's request (garbage, a
//   truncated message, a proto3 string that is not UTF-8) are INVALID_ARGUMENT saying the
//   request could not be parsed and why, naming the field where it can (Infer counts them
//   in seam_requests_total as method "unknown", as other refusals before validation).
//   Everything else behaves as a typed callback method would.
// Thread-safety: gRPC calls the handlers from many threads; all state is synchronized.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "seam/v1/policy.grpc.pb.h"
#include "server/metrics/server_metrics.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/repository/served_models.h"
#include "server/scheduler/batch_scheduler.h"
#include "server/service/policy_engine.h"
#include "server/service/raw_unary_call.h"
#include "server/service/request_validator.h"
#include "server/sessions/session_store.h"

namespace seam {

struct PolicyServiceOptions {
  BatchingOptions batching;  // queue capacity, max batch size, max queue delay
  int workers = 1;
  ServiceDefaults defaults;
  std::string server_version = "0.1.0";
  // Bearer token every PolicyService call must carry (access_control.h); "" = off. The
  // gRPC health service stays open, so load balancers and probes need no secret.
  std::string auth_token;
};

// seam.v1.PolicyService with every method a raw callback method (ByteBuffer in and out).
using RawCallbackPolicyService = seam::v1::PolicyService::WithRawCallbackMethod_GetMetadata<
    seam::v1::PolicyService::WithRawCallbackMethod_Infer<seam::v1::PolicyService::WithRawCallbackMethod_StartSession<
        seam::v1::PolicyService::WithRawCallbackMethod_EndSession<seam::v1::PolicyService::Service>>>>;

// An Infer call from a transport other than gRPC in this process (the openpi endpoint).
// The caller has authenticated it; everything after is the gRPC method's path.
struct LocalInferCall {
  seam::v1::InferRequest request;
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  std::function<bool()> cancelled;  // optional: true once the caller no longer wants the result
  // Called exactly once, with OK and the filled `response` or with the error: from a worker
  // thread, or before SubmitInfer returns when the call is refused before the queue.
  std::function<void(const Status&, seam::v1::InferResponse&)> done;
  std::string protocol = "local";    // its label in seam_protocol_requests_total
  seam::v1::InferResponse response;  // filled by the service
};

// A version's state as the proto reports it (GetMetadata's models, ModelControl's replies).
void FillModelVersionStatus(const ModelVersionInfo& info, seam::v1::ModelVersionStatus* out);

class PolicyService final : public RawCallbackPolicyService {
 public:
  // `sessions` and `metrics` are not owned and must outlive the service; metrics may be null.
  PolicyService(PolicyServiceOptions options, SessionStore* sessions, ServerMetrics* metrics);
  ~PolicyService() override;

  // --model: installs the loaded engine as version 1 of its bundle's name and starts the
  // workers. Call once, instead of StartWorkers.
  Status SetEngine(std::unique_ptr<PolicyEngine> engine, const std::string& path = "");
  // --model-repository: starts the workers; a ModelManager fills models().
  void StartWorkers();
  // What the service asks of an engine before it may serve: the server's defaults must be
  // valid for its bundle (ValidateServiceDefaults). The loader calls it for each version.
  Status AcceptEngine(const PolicyEngine& engine) const;
  ServedModels& models() { return models_; }
  // New Infer calls get UNAVAILABLE; queued ones still finish.
  void BeginDrain();
  // Closes the scheduler and joins the workers after they finish what is queued.
  void StopWorkers();
  bool ready() const { return workers_started_.load(std::memory_order_acquire) && models_.AnyReady(); }
  bool draining() const { return draining_.load(); }

  // The in-process API for other transports: the same validation, queue, batching,
  // sessions and metrics as the gRPC methods, without the bearer-token check.
  void SubmitInfer(std::unique_ptr<LocalInferCall> call);
  // The selected version's metadata (UNAVAILABLE until one is loaded; the selector's
  // refusals as in Infer) and every model's state.
  Result<seam::v1::ModelMetadata> Metadata(const VersionSelector& selector = {}) const;
  Result<std::string> StartLocalSession();
  Status EndLocalSession(const std::string& session_id);

  // `request`: the serialized request; `reply`: where the serialized response goes.
  grpc::ServerUnaryReactor* GetMetadata(grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
                                        grpc::ByteBuffer* reply) override;
  grpc::ServerUnaryReactor* Infer(grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
                                  grpc::ByteBuffer* reply) override;
  grpc::ServerUnaryReactor* StartSession(grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
                                         grpc::ByteBuffer* reply) override;
  grpc::ServerUnaryReactor* EndSession(grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
                                       grpc::ByteBuffer* reply) override;

 private:
  using Clock = std::chrono::steady_clock;
  using MetadataCall = RawUnaryCall<seam::v1::GetMetadataRequest, seam::v1::ModelMetadata>;
  using InferCall = RawUnaryCall<seam::v1::InferRequest, seam::v1::InferResponse>;
  using StartSessionCall = RawUnaryCall<seam::v1::StartSessionRequest, seam::v1::StartSessionResponse>;
  using EndSessionCall = RawUnaryCall<seam::v1::EndSessionRequest, seam::v1::EndSessionResponse>;
  // One admitted Infer call. The transport's side of it: the request (which `request`
  // views; it outlives the task), where the response goes, whether the caller still wants
  // it, and how to answer (exactly once).
  struct InferTask {
    const seam::v1::InferRequest* proto = nullptr;
    seam::v1::InferResponse* response = nullptr;
    std::function<Status()> still_wanted;
    std::function<void(const Status&)> reply;
    std::string protocol;
    std::unique_ptr<LocalInferCall> local;  // owns proto and response for in-process calls
    ServedModels::Handle model;             // the version that answers; held until the reply
    bool named_model = false;               // the request named a model, version or label
    InferenceRequest request;
    std::optional<SessionLease> lease;
    std::optional<TailPrior> prior;
    std::string prior_skip_reason;
    // Join telemetry: the previous chunk's last action the robot executed (robot units) and
    // the row of this chunk it executes first (d: the rows it skips for inference delay).
    std::vector<float> last_executed;
    int join_row = 0;
    Clock::time_point arrival;
    int64_t queue_us = 0;  // arrival until its batch was taken
    // seam_inflight_requests counts a call from its acceptance into the queue to its reply.
    ServerMetrics::InflightRequest inflight;
  };

  Status Authenticate(grpc::CallbackServerContext* context) const;
  // Validates, resolves the prior and queues `task` (its transport fields set); answers it
  // at once when any of that fails.
  void Admit(std::unique_ptr<InferTask> task, Clock::time_point deadline);
  void Refuse(InferTask& task, const Status& status, const char* method);
  Status ResolvePrior(InferTask& task);
  void WorkerLoop();
  void ProcessBatch(std::vector<std::unique_ptr<InferTask>>& batch);
  void RunRows(const std::vector<InferTask*>& live);  // rows of one version
  void Respond(InferTask& task, EngineResult& result);
  void FinishInfer(InferTask& task, const Status& status, const EngineTimings& timings);

  PolicyServiceOptions options_;
  SessionStore* sessions_;
  ServerMetrics* metrics_;
  ServedModels models_;
  std::atomic<bool> workers_started_{false};
  std::atomic<bool> draining_{false};
  std::atomic<uint64_t> next_chunk_id_{1};
  BatchScheduler<InferTask> scheduler_;
  std::vector<std::thread> workers_;
};

}  // namespace seam
