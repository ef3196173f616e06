#include "server/service/policy_service.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "proto/guidance_methods.h"
#include "common/micros.h"
#include "server/preprocess/quantile_normalizer.h"
#include "server/service/access_control.h"
#include "proto/grpc_status.h"

namespace seam {
namespace {

using Clock = SteadyClock;

seam::v1::GuidanceMethod ToProto(GuidanceKind kind) {
  switch (kind) {
    case GuidanceKind::kNone: return seam::v1::GUIDANCE_METHOD_NONE;
    case GuidanceKind::kSeam: return seam::v1::GUIDANCE_METHOD_SEAM;
    case GuidanceKind::kRtc: return seam::v1::GUIDANCE_METHOD_RTC;
    case GuidanceKind::kRtcNoJacobian: return seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN;
    case GuidanceKind::kBid: return seam::v1::GUIDANCE_METHOD_BID;
  }
  return seam::v1::GUIDANCE_METHOD_NONE;
}

// Replies at once from a handler thread.
template <typename Call>
grpc::ServerUnaryReactor* FinishNow(Call* call, const Status& status) {
  call->Reply(status);
  return call;
}

// gRPC deadlines are system_clock; the scheduler runs on steady_clock. "No deadline" is
// gRPC's far future, kept as the steady clock's far future (no overflow).
Clock::time_point SteadyDeadline(std::chrono::system_clock::time_point deadline) {
  const auto remaining = deadline - std::chrono::system_clock::now();
  if (remaining > std::chrono::hours(24 * 365)) return Clock::time_point::max();
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(remaining);
}

Status CheckStillWanted(grpc::CallbackServerContext* context) {
  if (context->IsCancelled()) return CancelledError("the client cancelled the call");
  if (std::chrono::system_clock::now() > context->deadline()) {
    return DeadlineExceededError("the deadline passed before the chunk was ready");
  }
  return Status::Ok();
}

// The one model a --model server serves is version 1 of its bundle's name.
constexpr int64_t kSingleModelVersion = 1;

VersionSelector SelectorOf(const std::string& name, int64_t version, const std::string& label) {
  return VersionSelector{name, version, label};
}

Result<QuantileNormalizer> ActionNormalizer(const BundleManifest& m) {
  return QuantileNormalizer::Create(m.action_stats.q01, m.action_stats.q99, m.action_stats.lerobot_eps);
}

}  // namespace

void FillModelVersionStatus(const ModelVersionInfo& info, seam::v1::ModelVersionStatus* out) {
  out->set_model_name(info.name);
  out->set_version(info.version);
  switch (info.state) {
    case ModelVersionState::kLoading: out->set_state(seam::v1::MODEL_VERSION_STATE_LOADING); break;
    case ModelVersionState::kReady: out->set_state(seam::v1::MODEL_VERSION_STATE_READY); break;
    case ModelVersionState::kFailed: out->set_state(seam::v1::MODEL_VERSION_STATE_FAILED); break;
    case ModelVersionState::kUnloading: out->set_state(seam::v1::MODEL_VERSION_STATE_UNLOADING); break;
  }
  out->set_message(info.message);
  for (const std::string& label : info.labels) out->add_labels(label);
  out->set_estimated_bytes(info.estimated_bytes);
  out->set_path(info.path);
  out->set_is_default(info.is_default);
}

PolicyService::PolicyService(PolicyServiceOptions options, SessionStore* sessions, ServerMetrics* metrics)
    : options_(std::move(options)), sessions_(sessions), metrics_(metrics), scheduler_(options_.batching) {}

PolicyService::~PolicyService() { StopWorkers(); }

Status PolicyService::AcceptEngine(const PolicyEngine& engine) const {
  const BundleManifest& m = engine.manifest();
  // Defaults that the bundle cannot honour are a configuration error, found when it loads
  // rather than on every request that leaves the field unset.
  SEAM_RETURN_IF_ERROR(ValidateServiceDefaults(options_.defaults, m));
  return ActionNormalizer(m).status();
}

Status PolicyService::SetEngine(std::unique_ptr<PolicyEngine> engine, const std::string& path) {
  SEAM_RETURN_IF_ERROR(AcceptEngine(*engine));
  auto served = std::make_shared<ServedVersion>();
  served->name = engine->manifest().name;
  served->version = kSingleModelVersion;
  served->path = path;
  served->engine = std::move(engine);
  models_.SetReady(std::move(served));
  StartWorkers();
  return Status::Ok();
}

void PolicyService::StartWorkers() {
  if (workers_started_.load()) return;
  for (int i = 0; i < std::max(1, options_.workers); ++i) workers_.emplace_back([this] { WorkerLoop(); });
  workers_started_.store(true, std::memory_order_release);
}

void PolicyService::BeginDrain() { draining_.store(true); }

void PolicyService::StopWorkers() {
  scheduler_.Close();
  for (auto& w : workers_) {
    if (w.joinable()) w.join();
  }
  workers_.clear();
}

grpc::ServerUnaryReactor* PolicyService::GetMetadata(grpc::CallbackServerContext* context,
                                                     const grpc::ByteBuffer* request, grpc::ByteBuffer* reply) {
  auto* call = new MetadataCall(reply);
  if (Status auth = Authenticate(context); !auth.ok()) return FinishNow(call, auth);
  if (Status parsed = call->Parse(request); !parsed.ok()) return FinishNow(call, parsed);
  Result<seam::v1::ModelMetadata> metadata =
      Metadata(SelectorOf(call->request.model_name(), call->request.model_version(), call->request.version_label()));
  if (!metadata.ok()) return FinishNow(call, metadata.status());
  call->response = std::move(metadata).value();
  return FinishNow(call, Status::Ok());
}

Result<seam::v1::ModelMetadata> PolicyService::Metadata(const VersionSelector& selector) const {
  if (!ready()) return UnavailableError("the model is still loading");
  SEAM_ASSIGN_OR_RETURN(ServedModels::Handle model, models_.Resolve(selector));
  seam::v1::ModelMetadata metadata;
  seam::v1::ModelMetadata* response = &metadata;
  const BundleManifest& m = model->manifest();
  response->set_model_name(model->name);
  response->set_model_config(m.config);
  response->set_model_version(m.expert_file.sha256.substr(0, 16));
  response->set_horizon(m.horizon);
  response->set_action_dim(m.action_dim);
  response->set_real_action_dim(m.real_action_dim);
  response->set_default_num_steps(m.default_num_steps);
  response->set_default_execute_steps(m.default_execute_steps);
  for (const auto& c : m.cameras) response->add_cameras(c);
  response->set_image_size(m.image_size);
  response->set_state_dim(m.state_dim);
  response->set_max_tokens(m.max_tokens);
  response->set_robot_profile(m.robot_profile);
  for (const std::string& prompt : m.example_prompts) response->add_example_prompts(prompt);
  response->set_version(model->version);
  for (const ModelVersionInfo& info : models_.List()) FillModelVersionStatus(info, response->add_models());
  for (const auto& [name, dims] : m.dim_groups) {
    auto& group = (*response->mutable_dim_groups())[name];
    for (int d : dims) group.add_dims(d);
  }
  ServiceDefaults d = options_.defaults;
  d.window = ResolveAutoWindow(d.window, m.horizon);
  // SEAM's entry carries the effective parameters a request with no guidance fields gets.
  auto fill_seam = [&m](const ServiceDefaults& s, seam::v1::GuidanceDefaults* g) {
    g->set_lambda(s.lambda);
    g->set_window(ResolveAutoWindow(s.window, m.horizon));
    g->set_dims(s.dims);
    g->set_schedule(std::string(VlsTimeScheduleName(s.seam_schedule)));
    g->set_row_profile(std::string(VlsRowProfileName(s.row_profile)));
    g->set_taper(s.row_profile == VlsRowProfile::kFlat ? 0.0 : s.taper);
    g->set_window_start(s.window_start);
    g->set_gate(s.gate);
    g->set_late_steps(s.seam_schedule == VlsTimeSchedule::kLate ? s.late_steps : 0);
  };
  for (GuidanceKind kind : kAllGuidanceKinds) {
    auto* g = response->add_guidance_methods();
    g->set_method(ToProto(kind));
    g->set_name(GuidanceKindName(kind));
    switch (kind) {
      case GuidanceKind::kNone: break;
      case GuidanceKind::kSeam: {
        fill_seam(d, g);
        // The paper's setting, one name away (GUIDANCE_METHOD_SEAM_PAPER).
        auto* paper = response->add_guidance_methods();
        paper->set_method(seam::v1::GUIDANCE_METHOD_SEAM_PAPER);
        paper->set_name(std::string(GuidanceMethodNameOr(seam::v1::GUIDANCE_METHOD_SEAM_PAPER, "seam-paper")));
        fill_seam(PaperSeamDefaults(d), paper);
        break;
      }
      case GuidanceKind::kRtc:
      case GuidanceKind::kRtcNoJacobian:
        g->set_beta(d.beta);
        g->set_dims(d.dims);
        g->set_schedule(std::string(PrefixScheduleName(d.schedule)));
        break;
      case GuidanceKind::kBid:
        g->set_num_candidates(d.num_candidates);
        g->set_dims(d.dims);
        g->set_schedule(std::string(PrefixScheduleName(d.schedule)));
        break;
    }
  }
  response->set_default_guidance(ToProto(d.method));
  response->set_server_version(options_.server_version);
  return metadata;
}

Status PolicyService::Authenticate(grpc::CallbackServerContext* context) const {
  return CheckCallToken(*context, options_.auth_token);
}

Status PolicyService::ResolvePrior(InferTask& task) {
  const InferenceRequest& r = task.request;
  const BundleManifest& m = task.model->manifest();
  SEAM_ASSIGN_OR_RETURN(const QuantileNormalizer normalizer, ActionNormalizer(m));
  if (!r.tail.empty()) {
    TailPrior prior;
    prior.rows = r.tail_rows;
    SEAM_ASSIGN_OR_RETURN(prior.normalized, NormalizePreviousTail(r.tail, r.tail_rows, normalizer));
    task.prior = std::move(prior);
    return Status::Ok();
  }
  if (!r.session) {
    task.prior_skip_reason = "no previous tail or session (first chunk of an episode)";
    return Status::Ok();
  }
  Result<SessionLease> lease = sessions_->Acquire(r.session->session_id);
  if (!lease.ok()) return lease.status().WithContext("session.session_id");
  task.lease.emplace(std::move(lease).value());
  const std::optional<SessionChunk>& last = task.lease->last_chunk();
  const uint64_t expected_id = last ? last->chunk_id : 0;
  if (r.session->chunk_id != expected_id) {
    return FailedPreconditionError("session.chunk_id " + std::to_string(r.session->chunk_id) +
                                   " is stale; the session's last chunk is " + std::to_string(expected_id));
  }
  if (!last) {
    task.prior_skip_reason = "the session has no previous chunk yet";
    return Status::Ok();
  }
  const bool same_version = last->model_name == task.model->name && last->model_version == task.model->version;
  if (!same_version && !task.named_model) {
    // Routed by PinnedModel a moment ago; only a concurrent request can have changed it.
    return Status(StatusCode::kAborted,
                  "session '" + r.session->session_id + "' moved to another model version meanwhile");
  }
  if (!same_version && last->dims != m.real_action_dim) {
    return FailedPreconditionError(
        fmt::format("the session's chunks have {} action dims and version {} of model '{}' has {}; start a new session",
                    last->dims, task.model->version, task.model->name, m.real_action_dim));
  }
  const int executed = r.session->executed_actions;
  // While this chunk was computed the robot went on with the previous one for d more rows,
  // then starts this one at row d: the join is after previous row executed + d − 1.
  const int last_row = std::min(executed + r.inference_delay, last->horizon) - 1;
  if (last_row >= 0 && !last->robot_actions.empty()) {
    const auto row = last->robot_actions.begin() + static_cast<ptrdiff_t>(last_row) * last->dims;
    task.last_executed.assign(row, row + last->dims);
    task.join_row = r.inference_delay;
  }
  if (executed >= last->horizon) {
    task.prior_skip_reason = "the previous chunk was fully executed: no tail to join";
    return Status::Ok();
  }
  if (r.inference_delay > last->horizon - executed) {
    return InvalidArgumentError("inference_delay must be in [0, " + std::to_string(last->horizon - executed) +
                                "] (the session's unexecuted rows), got " + std::to_string(r.inference_delay));
  }
  TailPrior prior;
  // A tail longer than this version's chunk joins only where the chunks overlap.
  prior.rows = std::min(last->horizon - executed, m.horizon);
  const auto first = static_cast<ptrdiff_t>(executed) * last->dims;
  const auto end = first + static_cast<ptrdiff_t>(prior.rows) * last->dims;
  if (same_version) {
    prior.normalized.assign(last->actions.begin() + first, last->actions.begin() + end);
  } else {
    // Another version's action stats: the tail in robot units, re-normalized for this one.
    const std::vector<float> tail(last->robot_actions.begin() + first, last->robot_actions.begin() + end);
    SEAM_ASSIGN_OR_RETURN(prior.normalized, NormalizePreviousTail(tail, prior.rows, normalizer));
  }
  task.prior = std::move(prior);
  return Status::Ok();
}

grpc::ServerUnaryReactor* PolicyService::Infer(grpc::CallbackServerContext* context, const grpc::ByteBuffer* request,
                                               grpc::ByteBuffer* reply) {
  const auto arrival = Clock::now();
  auto* call = new InferCall(reply);
  auto reject = [&](const Status& status) {
    if (metrics_) {
      metrics_->RecordRequest(status.code(), "unknown", RequestTimings{});
      metrics_->RecordProtocolRequest("grpc", status.code());
    }
    return FinishNow(call, status);
  };
  if (Status auth = Authenticate(context); !auth.ok()) return reject(auth);
  if (Status parsed = call->Parse(request); !parsed.ok()) return reject(parsed);
  auto task = std::make_unique<InferTask>();
  task->arrival = arrival;
  task->proto = &call->request;
  task->response = &call->response;
  task->still_wanted = [context] { return CheckStillWanted(context); };
  task->reply = [call](const Status& status) { call->Reply(status); };
  task->protocol = "grpc";
  Admit(std::move(task), SteadyDeadline(context->deadline()));
  return call;
}

void PolicyService::SubmitInfer(std::unique_ptr<LocalInferCall> call) {
  auto task = std::make_unique<InferTask>();
  task->arrival = Clock::now();
  task->proto = &call->request;
  task->response = &call->response;
  LocalInferCall* raw = call.get();
  task->still_wanted = [raw]() -> Status {
    if (raw->cancelled && raw->cancelled()) return CancelledError("the client went away");
    if (Clock::now() > raw->deadline) return DeadlineExceededError("the deadline passed before the chunk was ready");
    return Status::Ok();
  };
  // The task owns the call, so `raw` lives until the reply, which is the task's last act.
  task->reply = [raw](const Status& status) { raw->done(status, raw->response); };
  task->protocol = call->protocol;
  const Clock::time_point deadline = call->deadline;
  task->local = std::move(call);
  Admit(std::move(task), deadline);
}

void PolicyService::Refuse(InferTask& task, const Status& status, const char* method) {
  if (metrics_) {
    // Refused before routing: no model answered ("unknown"), whatever the request named.
    metrics_->RecordRequest(status.code(), method, RequestTimings{}, task.model ? task.model->name : "",
                            task.model ? task.model->version : 0);
    metrics_->RecordProtocolRequest(task.protocol, status.code());
  }
  task.reply(status);
}

void PolicyService::Admit(std::unique_ptr<InferTask> task, Clock::time_point deadline) {
  if (!ready()) return Refuse(*task, UnavailableError("the model is still loading; retry shortly"), "unknown");
  if (draining_.load()) {
    return Refuse(*task, UnavailableError("the server is draining for shutdown; retry on another replica"), "unknown");
  }
  const seam::v1::InferRequest& proto = *task->proto;
  const VersionSelector selector = SelectorOf(proto.model_name(), proto.model_version(), proto.version_label());
  task->named_model = !selector.name.empty() || selector.version != 0 || !selector.label.empty();
  std::optional<Result<ServedModels::Handle>> routed;
  if (!task->named_model && proto.has_session()) {
    // A session stays on the version that produced its last chunk.
    if (std::optional<SessionModel> pinned = sessions_->PinnedModel(proto.session().session_id());
        pinned && pinned->version != 0) {
      routed = models_.ResolvePinned(pinned->name, pinned->version);
    }
  }
  if (!routed) routed = models_.Resolve(selector);
  if (!routed->ok()) return Refuse(*task, routed->status(), "unknown");
  task->model = std::move(*routed).value();
  ServiceDefaults defaults = options_.defaults;
  defaults.window = ResolveAutoWindow(defaults.window, task->model->manifest().horizon);
  Result<InferenceRequest> validated = ValidateInferRequest(proto, task->model->manifest(), defaults);
  if (!validated.ok()) return Refuse(*task, validated.status(), "unknown");
  task->request = std::move(validated).value();
  const char* method = GuidanceKindName(task->request.guidance.method);
  if (Status prior = ResolvePrior(*task); !prior.ok()) {
    task->lease.reset();
    return Refuse(*task, prior, method);
  }

  if (metrics_) task->inflight = metrics_->TrackInflight();
  if (Status pushed = scheduler_.TryPush(task, deadline); !pushed.ok()) {
    // TryPush leaves the task with us when it refuses it.
    task->lease.reset();
    task->inflight.Finish();
    Refuse(*task, pushed, method);
  }
  if (metrics_) metrics_->SetQueueDepth(static_cast<int>(scheduler_.size()));
}

void PolicyService::WorkerLoop() {
  // One batch per iteration, destroyed at its end: its tasks hold their model versions, and
  // a batch kept while waiting for the next would keep an unloaded version's memory.
  while (true) {
    auto batch = scheduler_.WaitForBatch();
    if (batch.closed) break;
    const auto taken = Clock::now();
    if (metrics_) metrics_->SetQueueDepth(static_cast<int>(scheduler_.size()));
    for (auto& task : batch.expired) {
      task->queue_us = MicrosBetween(task->arrival, taken);
      FinishInfer(*task, DeadlineExceededError("the deadline passed while the request waited in the queue"),
                  EngineTimings{});
    }
    for (auto& task : batch.ready) task->queue_us = MicrosBetween(task->arrival, taken);
    if (!batch.ready.empty()) ProcessBatch(batch.ready);
  }
}

void PolicyService::ProcessBatch(std::vector<std::unique_ptr<InferTask>>& batch) {
  std::vector<InferTask*> live;
  for (auto& task : batch) {
    // A call cancelled or timed out in the queue is answered without compute.
    if (Status wanted = task->still_wanted(); !wanted.ok()) {
      FinishInfer(*task, wanted, EngineTimings{});
      continue;
    }
    live.push_back(task.get());
  }
  if (live.empty()) return;
  if (metrics_) metrics_->RecordBatch(static_cast<int>(live.size()));
  // Rows of one version share its engine; a batch that mixes versions runs them in turn,
  // in the order their first rows arrived.
  std::vector<InferTask*> group;
  while (!live.empty()) {
    const ServedVersion* model = live.front()->model.get();
    group.clear();
    auto rest = std::stable_partition(live.begin(), live.end(), [&](InferTask* t) { return t->model.get() == model; });
    group.assign(live.begin(), rest);
    live.erase(live.begin(), rest);
    RunRows(group);
  }
}

void PolicyService::RunRows(const std::vector<InferTask*>& live) {
  std::vector<EngineRow> rows;
  rows.reserve(live.size());
  for (InferTask* t : live) rows.push_back(EngineRow{&t->request, &t->prior, [t] { return t->still_wanted(); }});
  std::vector<Result<EngineResult>> results = live.front()->model->engine->RunBatch(rows);
  for (size_t i = 0; i < live.size(); ++i) {
    if (!results[i].ok()) {
      FinishInfer(*live[i], results[i].status(), EngineTimings{});
      continue;
    }
    Respond(*live[i], *results[i]);
  }
}

void PolicyService::Respond(InferTask& task, EngineResult& r) {
  const BundleManifest& m = task.model->manifest();
  const uint64_t chunk_id = next_chunk_id_.fetch_add(1);
  seam::v1::InferResponse* out = task.response;
  auto* actions = out->mutable_actions();
  actions->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  actions->add_shape(m.horizon);
  actions->add_shape(m.real_action_dim);
  actions->mutable_data()->assign(reinterpret_cast<const char*>(r.actions.data()), r.actions.size() * sizeof(float));
  out->set_chunk_id(chunk_id);
  out->set_seed(r.seed);
  out->set_num_steps(r.num_steps);
  out->set_request_id(task.request.request_id);
  out->set_model_name(task.model->name);
  out->set_model_version(task.model->version);
  auto* g = out->mutable_guidance();
  g->set_requested(ToProto(r.guidance.requested));
  g->set_applied(ToProto(r.guidance.applied));
  g->set_skipped_reason(r.guidance.skipped_reason.empty() && r.guidance.applied != r.guidance.requested
                            ? task.prior_skip_reason
                            : r.guidance.skipped_reason);
  g->set_lambda(r.guidance.lambda);
  g->set_window(r.guidance.window);
  for (int d : r.guidance.dims) g->add_dims(d);
  g->set_beta(r.guidance.beta);
  g->set_schedule(r.guidance.schedule);
  g->set_inference_delay(r.guidance.inference_delay);
  g->set_num_candidates(r.guidance.num_candidates);
  g->set_chosen_candidate(r.guidance.chosen_candidate);
  g->set_row_profile(r.guidance.row_profile);
  g->set_taper(r.guidance.taper);
  g->set_window_start(r.guidance.window_start);
  g->set_gate(r.guidance.gate);
  g->set_late_steps(r.guidance.late_steps);
  if (task.lease) {
    if (metrics_ && !task.last_executed.empty() && task.join_row + 1 < m.horizon) {
      // The robot switches from the previous chunk's last executed action to the first two
      // it executes of this one: the paper's boundary jerk and discontinuity, live, per method.
      (void)metrics_->RecordJoin(GuidanceKindName(r.guidance.applied), task.last_executed.data(),
                                 r.actions.data() + static_cast<ptrdiff_t>(task.join_row) * m.real_action_dim,
                                 m.real_action_dim);
    }
    task.lease->Commit(SessionChunk{chunk_id, m.horizon, m.real_action_dim, std::move(r.normalized), r.actions,
                                    task.model->name, task.model->version});
  }
  FinishInfer(task, Status::Ok(), r.timings);
}

void PolicyService::FinishInfer(InferTask& task, const Status& status, const EngineTimings& timings) {
  const int64_t queue_us = task.queue_us;
  task.lease.reset();  // before the reply: the robot's next request must find the session free
  const int64_t total_us = MicrosBetween(task.arrival, Clock::now());
  if (status.ok()) {
    auto* t = task.response->mutable_timing();
    t->set_queue_us(queue_us);
    t->set_preprocess_us(timings.preprocess_us);
    t->set_prefix_us(timings.prefix_us);
    t->set_denoise_us(timings.denoise_us);
    t->set_guidance_us(timings.guidance_us);
    t->set_total_us(total_us);
    t->set_batch_size(timings.batch_size);
  } else if (status.code() == StatusCode::kInternal) {
    spdlog::error("request '{}' failed: {}", task.request.request_id, status.ToString());
  }
  if (metrics_) {
    RequestTimings rt;
    rt.queue_us = queue_us;
    rt.preprocess_us = timings.preprocess_us;
    rt.prefix_us = timings.prefix_us;
    rt.denoise_us = timings.denoise_us;
    rt.total_us = total_us;
    metrics_->RecordRequest(status.code(), GuidanceKindName(task.request.guidance.method), rt,
                            task.model ? task.model->name : "", task.model ? task.model->version : 0);
  }
  if (metrics_) metrics_->RecordProtocolRequest(task.protocol, status.code());
  task.inflight.Finish();
  task.reply(status);
}

grpc::ServerUnaryReactor* PolicyService::StartSession(grpc::CallbackServerContext* context,
                                                      const grpc::ByteBuffer* request, grpc::ByteBuffer* reply) {
  auto* call = new StartSessionCall(reply);
  if (Status auth = Authenticate(context); !auth.ok()) return FinishNow(call, auth);
  if (Status parsed = call->Parse(request); !parsed.ok()) return FinishNow(call, parsed);
  if (!ready() || draining_.load()) return FinishNow(call, UnavailableError("the server is not serving"));
  Result<std::string> id = sessions_->Start(call->request.session_id());
  if (!id.ok()) return FinishNow(call, id.status());
  call->response.set_session_id(*id);
  call->response.set_idle_timeout_ms(sessions_->idle_timeout().count());
  if (metrics_) metrics_->SetActiveSessions(static_cast<int>(sessions_->size()));
  return FinishNow(call, Status::Ok());
}

grpc::ServerUnaryReactor* PolicyService::EndSession(grpc::CallbackServerContext* context,
                                                    const grpc::ByteBuffer* request, grpc::ByteBuffer* reply) {
  auto* call = new EndSessionCall(reply);
  if (Status auth = Authenticate(context); !auth.ok()) return FinishNow(call, auth);
  if (Status parsed = call->Parse(request); !parsed.ok()) return FinishNow(call, parsed);
  Status ended = sessions_->End(call->request.session_id());
  if (metrics_) metrics_->SetActiveSessions(static_cast<int>(sessions_->size()));
  return FinishNow(call, ended);
}

Result<std::string> PolicyService::StartLocalSession() {
  if (!ready() || draining_.load()) return UnavailableError("the server is not serving");
  Result<std::string> id = sessions_->Start("");
  if (metrics_ && id.ok()) metrics_->SetActiveSessions(static_cast<int>(sessions_->size()));
  return id;
}

Status PolicyService::EndLocalSession(const std::string& session_id) {
  Status ended = sessions_->End(session_id);
  if (metrics_) metrics_->SetActiveSessions(static_cast<int>(sessions_->size()));
  return ended;
}

}  // namespace seam
