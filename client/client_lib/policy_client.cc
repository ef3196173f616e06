#include "client/client_lib/policy_client.h"

#include <atomic>
#include <thread>
#include <utility>

#include <grpc/grpc.h>
#include <grpcpp/alarm.h>
#include <grpcpp/client_context.h>
#include <grpcpp/create_channel.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/support/channel_arguments.h>

#include "client/client_lib/channel_config.h"
#include "proto/grpc_status.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace seam {
namespace {

std::shared_ptr<grpc::ChannelCredentials> ChannelCredentials(const PolicyClientOptions& options) {
  if (!options.tls) return grpc::InsecureChannelCredentials();
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = options.tls_root_certs;
  ssl.pem_private_key = options.tls_client_key;
  ssl.pem_cert_chain = options.tls_client_cert;
  return grpc::SslCredentials(ssl);
}

using Clock = std::chrono::system_clock;

// The error of the last attempt; when there were retries the message says so, because
// "connection refused" alone hides that the client already waited through its backoff.
Status FinalError(const Status& last, const char* method, int attempts) {
  if (attempts <= 1) return last;
  return Status(last.code(),
                last.message() + " (" + method + ": gave up after " + std::to_string(attempts) + " attempts)");
}

// Whether a failed attempt may be retried at all (the deadline is checked separately).
bool ShouldRetry(const Status& error, bool repeatable, const Backoff& backoff, const RetryOptions& retry) {
  return IsRetryable(error.code(), repeatable) && backoff.retries() < retry.max_retries;
}

// An UNAVAILABLE that would have been retried if the call were safe to repeat.
bool HeldBack(const Status& error, bool repeatable, const RetryOptions& retry) {
  return !repeatable && IsRetryable(error.code()) && retry.max_retries > 0;
}

Status NotRetriedError(const Status& last, const char* method) {
  return Status(last.code(), last.message() + " (" + method +
                                 ": not retried: the request has no seed or initial_noise, so "
                                 "it may have run; set a seed to make it safe to retry)");
}

grpc::ChannelArguments BaseChannelArguments(const PolicyClientOptions& options) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_message_bytes);
  args.SetMaxSendMessageSize(options.max_message_bytes);
  return args;
}

}  // namespace

struct PolicyClient::Counters {
  std::atomic<uint64_t> calls{0};
  std::atomic<uint64_t> attempts{0};
  std::atomic<uint64_t> retried_calls{0};
  std::atomic<uint64_t> unretried_unavailable{0};

  // One finished call's totals.
  void Record(int call_attempts, bool held_back) {
    calls.fetch_add(1, std::memory_order_relaxed);
    attempts.fetch_add(static_cast<uint64_t>(call_attempts), std::memory_order_relaxed);
    if (call_attempts > 1) retried_calls.fetch_add(1, std::memory_order_relaxed);
    if (held_back) unretried_unavailable.fetch_add(1, std::memory_order_relaxed);
  }
};

std::string_view HealthStateName(HealthState state) {
  switch (state) {
    case HealthState::kServing: return "SERVING";
    case HealthState::kNotServing: return "NOT_SERVING";
    case HealthState::kServiceUnknown: return "SERVICE_UNKNOWN";
    case HealthState::kUnknown: break;
  }
  return "UNKNOWN";
}

// One InferAsync call across its attempts. Owned by shared_ptrs held by the pending gRPC
// callback or alarm, so it lives exactly as long as the call, independent of the client.
struct PolicyClient::AsyncInferCall {
  AsyncInferCall(std::shared_ptr<seam::v1::PolicyService::Stub> s, std::shared_ptr<Counters> c,
                 const PolicyClientOptions& o, uint64_t jitter_seed)
      : stub(std::move(s)),
        counters(std::move(c)),
        retry(o.retry),
        wait_for_ready(o.wait_for_ready),
        backoff(o.retry, jitter_seed),
        authorization(o.auth_token.empty() ? "" : "Bearer " + o.auth_token) {}

  static void StartAttempt(const std::shared_ptr<AsyncInferCall>& call) {
    call->contexts.push_back(std::make_unique<grpc::ClientContext>());
    grpc::ClientContext* context = call->contexts.back().get();
    context->set_deadline(call->deadline);
    if (!call->authorization.empty()) context->AddMetadata("authorization", call->authorization);
    context->set_wait_for_ready(call->wait_for_ready);
    if (call->repeatable) context->AddMetadata(kIdempotentMetadataKey, "1");
    call->response.Clear();
    ++call->attempts;
    call->stub->async()->Infer(context, &call->request, &call->response,
                               [call](grpc::Status status) { OnAttemptDone(call, status); });
  }

  static void OnAttemptDone(const std::shared_ptr<AsyncInferCall>& call, const grpc::Status& status) {
    if (status.ok()) {
      call->Finish(std::move(call->response));
      return;
    }
    Status error = FromGrpcStatus(status);
    if (HeldBack(error, call->repeatable, call->retry)) {
      call->Finish(NotRetriedError(error, "Infer"), /*held_back=*/true);
      return;
    }
    if (ShouldRetry(error, call->repeatable, call->backoff, call->retry)) {
      const auto delay = call->backoff.Next();
      const auto wake = Clock::now() + delay;
      if (wake < call->deadline) {
        // Alarms are kept until the call ends: one is never destroyed while its own
        // callback might still be running.
        call->alarms.push_back(std::make_unique<grpc::Alarm>());
        call->alarms.back()->Set(wake, [call, error](bool fired) {
          if (fired) {
            StartAttempt(call);
          } else {
            call->Finish(FinalError(error, "Infer", call->attempts));
          }
        });
        return;
      }
    }
    call->Finish(FinalError(error, "Infer", call->attempts));
  }

  void Finish(Result<seam::v1::InferResponse> result, bool held_back = false) {
    counters->Record(attempts, held_back);
    InferCallback callback = std::move(done);
    done = nullptr;
    if (callback) callback(std::move(result));
  }

  std::shared_ptr<seam::v1::PolicyService::Stub> stub;
  std::shared_ptr<Counters> counters;
  RetryOptions retry;
  bool wait_for_ready;
  bool repeatable = false;  // IsIdempotentInfer(request)
  Backoff backoff;
  Clock::time_point deadline;
  seam::v1::InferRequest request;
  seam::v1::InferResponse response;
  InferCallback done;
  int attempts = 0;
  // Attempts run one after another, so these are only touched by one thread at a time.
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::string authorization;  // the metadata value, "" = none
  std::vector<std::unique_ptr<grpc::Alarm>> alarms;
};

Result<std::unique_ptr<PolicyClient>> PolicyClient::Create(const PolicyClientOptions& options) {
  if (options.default_deadline.count() <= 0) {
    return InvalidArgumentError("default_deadline must be positive, got " +
                                std::to_string(options.default_deadline.count()) + " ms");
  }
  if (options.max_message_bytes <= 0) {
    return InvalidArgumentError("max_message_bytes must be positive, got " + std::to_string(options.max_message_bytes));
  }
  SEAM_RETURN_IF_ERROR(ValidateRetryOptions(options.retry));
  SEAM_ASSIGN_OR_RETURN(ChannelPlan plan, PlanChannel(options.targets));

  grpc::ChannelArguments args = BaseChannelArguments(options);
  args.SetServiceConfigJSON(ServiceConfigJson(options.health_checking, options.health_service_name));
  // Retries are this class's (with the deadline and the count it documents); gRPC keeps
  // only its transparent retries of calls that never reached a server.
  if (options.tls_client_cert.empty() != options.tls_client_key.empty()) {
    return InvalidArgumentError("tls_client_cert and tls_client_key go together (mutual TLS needs both)");
  }
  if (!options.tls && (!options.tls_client_cert.empty() || !options.tls_root_certs.empty())) {
    return InvalidArgumentError("TLS certificates were given but tls is off");
  }
  std::shared_ptr<grpc::Channel> channel = grpc::CreateCustomChannel(plan.target, ChannelCredentials(options), args);
  return std::unique_ptr<PolicyClient>(
      new PolicyClient(options, std::move(plan.target), std::move(plan.probe_targets), std::move(channel)));
}

PolicyClient::PolicyClient(PolicyClientOptions options, std::string channel_target,
                           std::vector<std::string> probe_targets, std::shared_ptr<grpc::Channel> channel)
    : options_(std::move(options)),
      channel_target_(std::move(channel_target)),
      probe_targets_(std::move(probe_targets)),
      channel_(std::move(channel)),
      stub_(seam::v1::PolicyService::NewStub(channel_)),
      counters_(std::make_shared<Counters>()),
      jitter_rng_(std::random_device{}()),
      probe_channels_(probe_targets_.size()) {}

PolicyClient::~PolicyClient() = default;

Clock::time_point PolicyClient::DeadlineFrom(std::optional<std::chrono::milliseconds> deadline) const {
  return Clock::now() + deadline.value_or(options_.default_deadline);
}

uint64_t PolicyClient::NextJitterSeed() {
  std::lock_guard<std::mutex> lock(mutex_);
  return jitter_rng_();
}

PolicyClientCounters PolicyClient::counters() const {
  PolicyClientCounters out;
  out.calls = counters_->calls.load(std::memory_order_relaxed);
  out.attempts = counters_->attempts.load(std::memory_order_relaxed);
  out.retried_calls = counters_->retried_calls.load(std::memory_order_relaxed);
  out.unretried_unavailable = counters_->unretried_unavailable.load(std::memory_order_relaxed);
  return out;
}

template <typename Response, typename Attempt>
Result<Response> PolicyClient::CallWithRetries(const char* method, bool repeatable, Clock::time_point deadline,
                                               Attempt attempt) {
  Backoff backoff(options_.retry, NextJitterSeed());
  int attempts = 0;
  while (true) {
    grpc::ClientContext context;
    context.set_deadline(deadline);
    context.set_wait_for_ready(options_.wait_for_ready);
    if (!options_.auth_token.empty()) context.AddMetadata("authorization", "Bearer " + options_.auth_token);
    Response response;
    const grpc::Status status = attempt(&context, &response);
    ++attempts;
    if (status.ok()) {
      counters_->Record(attempts, false);
      return response;
    }
    const Status error = FromGrpcStatus(status);
    if (HeldBack(error, repeatable, options_.retry)) {
      counters_->Record(attempts, true);
      return NotRetriedError(error, method);
    }
    if (!ShouldRetry(error, repeatable, backoff, options_.retry)) {
      counters_->Record(attempts, false);
      return FinalError(error, method, attempts);
    }
    const auto delay = backoff.Next();
    if (Clock::now() + delay >= deadline) {
      counters_->Record(attempts, false);
      return FinalError(error, method, attempts);
    }
    std::this_thread::sleep_for(delay);
  }
}

Result<seam::v1::ModelMetadata> PolicyClient::GetMetadata(std::optional<std::chrono::milliseconds> deadline) {
  return GetMetadataFor(ModelSelector{}, deadline);
}

Result<seam::v1::ModelMetadata> PolicyClient::GetMetadataFor(const ModelSelector& model,
                                                             std::optional<std::chrono::milliseconds> deadline) {
  SEAM_RETURN_IF_ERROR(ValidateModelSelector(model));
  seam::v1::GetMetadataRequest request;
  ApplyModelSelector(model, &request);
  return CallWithRetries<seam::v1::ModelMetadata>("GetMetadata", /*repeatable=*/true, DeadlineFrom(deadline),
                                                  [&](grpc::ClientContext* context, seam::v1::ModelMetadata* response) {
                                                    return stub_->GetMetadata(context, request, response);
                                                  });
}

Result<seam::v1::InferResponse> PolicyClient::Infer(const seam::v1::InferRequest& request,
                                                    std::optional<std::chrono::milliseconds> deadline) {
  const bool idempotent = IsIdempotentInfer(request);
  return CallWithRetries<seam::v1::InferResponse>("Infer", idempotent, DeadlineFrom(deadline),
                                                  [&](grpc::ClientContext* context, seam::v1::InferResponse* response) {
                                                    if (idempotent) context->AddMetadata(kIdempotentMetadataKey, "1");
                                                    return stub_->Infer(context, request, response);
                                                  });
}

void PolicyClient::InferAsync(seam::v1::InferRequest request, InferCallback done,
                              std::optional<std::chrono::milliseconds> deadline) {
  auto call = std::make_shared<AsyncInferCall>(stub_, counters_, options_, NextJitterSeed());
  call->deadline = DeadlineFrom(deadline);
  call->repeatable = IsIdempotentInfer(request);
  call->request = std::move(request);
  call->done = std::move(done);
  AsyncInferCall::StartAttempt(call);
}

Result<seam::v1::StartSessionResponse> PolicyClient::StartSession(const std::string& session_id,
                                                                  std::optional<std::chrono::milliseconds> deadline) {
  seam::v1::StartSessionRequest request;
  request.set_session_id(session_id);
  return CallWithRetries<seam::v1::StartSessionResponse>(
      "StartSession", /*repeatable=*/true, DeadlineFrom(deadline),
      [&](grpc::ClientContext* context, seam::v1::StartSessionResponse* response) {
        return stub_->StartSession(context, request, response);
      });
}

Status PolicyClient::EndSession(const std::string& session_id, std::optional<std::chrono::milliseconds> deadline) {
  seam::v1::EndSessionRequest request;
  request.set_session_id(session_id);
  Result<seam::v1::EndSessionResponse> result = CallWithRetries<seam::v1::EndSessionResponse>(
      "EndSession", /*repeatable=*/true, DeadlineFrom(deadline),
      [&](grpc::ClientContext* context, seam::v1::EndSessionResponse* response) {
        return stub_->EndSession(context, request, response);
      });
  return result.ok() ? Status::Ok() : result.status();
}

std::shared_ptr<grpc::Channel> PolicyClient::ProbeChannel(size_t index) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!probe_channels_[index]) {
    // A plain pick_first channel to this one target that never health-checks its
    // subchannel: it reaches a NOT_SERVING server, which the balanced channel would not.
    grpc::ChannelArguments args = BaseChannelArguments(options_);
    args.SetInt(GRPC_ARG_INHIBIT_HEALTH_CHECKING, 1);
    probe_channels_[index] = grpc::CreateCustomChannel(probe_targets_[index], ChannelCredentials(options_), args);
  }
  return probe_channels_[index];
}

std::vector<TargetHealth> PolicyClient::CheckTargets(std::optional<std::chrono::milliseconds> deadline) {
  const Clock::time_point until = DeadlineFrom(deadline);
  std::vector<TargetHealth> out;
  for (size_t i = 0; i < probe_targets_.size(); ++i) {
    TargetHealth health;
    health.target = probe_targets_[i];
    auto stub = grpc::health::v1::Health::NewStub(ProbeChannel(i));
    grpc::ClientContext context;
    context.set_deadline(until);
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(options_.health_service_name);
    grpc::health::v1::HealthCheckResponse response;
    const grpc::Status status = stub->Check(&context, request, &response);
    if (status.ok()) {
      switch (response.status()) {
        case grpc::health::v1::HealthCheckResponse::SERVING: health.state = HealthState::kServing; break;
        case grpc::health::v1::HealthCheckResponse::NOT_SERVING: health.state = HealthState::kNotServing; break;
        case grpc::health::v1::HealthCheckResponse::SERVICE_UNKNOWN: health.state = HealthState::kServiceUnknown; break;
        default: health.state = HealthState::kUnknown; break;
      }
    } else if (status.error_code() == grpc::StatusCode::NOT_FOUND) {
      // Check's way of saying the server has no status for that service name.
      health.state = HealthState::kServiceUnknown;
    } else {
      health.rpc_status = FromGrpcStatus(status);
    }
    out.push_back(std::move(health));
  }
  return out;
}

Result<bool> PolicyClient::CheckHealth(std::optional<std::chrono::milliseconds> deadline) {
  const std::vector<TargetHealth> targets = CheckTargets(deadline);
  bool any_answered = false;
  for (const TargetHealth& t : targets) {
    if (t.rpc_status.ok()) {
      any_answered = true;
      if (t.state == HealthState::kServing) return true;
    }
  }
  if (any_answered) return false;
  const TargetHealth& first = targets.front();
  return first.rpc_status.WithContext("health check of '" + first.target + "'");
}

}  // namespace seam
