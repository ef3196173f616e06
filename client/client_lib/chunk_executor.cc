#include "client/client_lib/chunk_executor.h"

#include <utility>

#include "client/client_lib/tensor_codec.h"

namespace seam {
namespace {

using SteadyClock = std::chrono::steady_clock;

double MillisecondsBetween(SteadyClock::time_point from, SteadyClock::time_point to) {
  return std::chrono::duration<double, std::milli>(to - from).count();
}

}  // namespace

Result<std::unique_ptr<ChunkExecutor>> ChunkExecutor::Create(
    PolicyClient* client, const seam::v1::ModelMetadata& metadata,
    ChunkExecutorOptions options) {
  if (client == nullptr) return InvalidArgumentError("ChunkExecutor: client is null");
  const int horizon = metadata.horizon();
  const int dims = metadata.real_action_dim();
  if (horizon <= 0) {
    return InvalidArgumentError("metadata.horizon must be positive, got " +
                                std::to_string(horizon));
  }
  if (dims <= 0) {
    return InvalidArgumentError("metadata.real_action_dim must be positive, got " +
                                std::to_string(dims));
  }
  if (options.execute_steps < 0) {
    return InvalidArgumentError("execute_steps must be >= 0 (0 = the metadata's default), got " +
                                std::to_string(options.execute_steps));
  }
  const int k = options.execute_steps > 0 ? options.execute_steps
                                          : metadata.default_execute_steps();
  if (k < 1 || k > horizon) {
    return InvalidArgumentError(
        "execute_steps must be in [1, horizon = " + std::to_string(horizon) + "], got " +
        std::to_string(k) +
        (options.execute_steps > 0 ? "" : " (metadata.default_execute_steps)"));
  }
  if (options.prefetch_steps < 0 || options.prefetch_steps > k) {
    return InvalidArgumentError("prefetch_steps must be in [0, execute_steps = " +
                                std::to_string(k) + "], got " +
                                std::to_string(options.prefetch_steps));
  }
  std::unique_ptr<ChunkExecutor> executor(
      new ChunkExecutor(client, std::move(options), horizon, dims, k));
  if (executor->options_.mode == ChunkMode::kSession) {
    SEAM_ASSIGN_OR_RETURN(
        const seam::v1::StartSessionResponse started,
        client->StartSession(executor->options_.session_id, executor->options_.deadline));
    if (started.session_id().empty()) {
      return InternalError("StartSessionResponse.session_id: the server returned no id");
    }
    executor->session_id_ = started.session_id();
    executor->session_open_ = true;
  }
  return executor;
}

ChunkExecutor::ChunkExecutor(PolicyClient* client, ChunkExecutorOptions options, int horizon,
                             int dims, int execute_steps)
    : client_(client),
      options_(std::move(options)),
      horizon_(horizon),
      dims_(dims),
      execute_steps_(execute_steps) {}

ChunkExecutor::~ChunkExecutor() { static_cast<void>(Close()); }

Status ChunkExecutor::Close() {
  if (pending_) {
    std::unique_lock<std::mutex> lock(pending_->mutex);
    pending_->ready.wait(lock, [this] { return pending_->result.has_value(); });
    lock.unlock();
    pending_.reset();
  }
  if (!session_open_) return Status::Ok();
  session_open_ = false;
  return client_->EndSession(session_id_, options_.deadline);
}

Result<seam::v1::InferRequest> ChunkExecutor::BuildRequest(
    const ObservationProvider& observe) const {
  SEAM_ASSIGN_OR_RETURN(seam::v1::Observation observation, observe());
  seam::v1::InferRequest request;
  *request.mutable_observation() = std::move(observation);
  const bool have_chunk = !chunk_.empty();
  if (options_.mode == ChunkMode::kStateless) {
    // The rows the robot will not execute: the ones the new chunk should join.
    const int tail_rows = horizon_ - execute_steps_;
    if (have_chunk && tail_rows > 0) {
      const size_t offset = static_cast<size_t>(execute_steps_) * static_cast<size_t>(dims_);
      const std::vector<int64_t> shape = {tail_rows, dims_};
      SEAM_ASSIGN_OR_RETURN(*request.mutable_previous_tail(),
                            MakeFloatTensor(chunk_.data() + offset, chunk_.size() - offset,
                                            shape, "InferRequest.previous_tail"));
    }
  } else {
    seam::v1::SessionProgress* session = request.mutable_session();
    session->set_session_id(session_id_);
    session->set_chunk_id(have_chunk ? chunk_id_ : 0);
    session->set_executed_actions(have_chunk ? execute_steps_ : 0);
  }
  *request.mutable_guidance() = options_.guidance;
  if (options_.base_seed) request.set_seed(*options_.base_seed + chunks_received_);
  if (options_.num_steps) request.set_num_steps(*options_.num_steps);
  request.set_request_id(options_.request_id_prefix + std::to_string(chunks_received_));
  return request;
}

bool ChunkExecutor::StartPrefetch(const ObservationProvider& observe) {
  Result<seam::v1::InferRequest> request = BuildRequest(observe);
  if (!request.ok()) return false;
  auto pending = std::make_shared<Pending>();
  pending->sent_at = SteadyClock::now();
  pending->request_step = steps_;
  pending_ = pending;
  client_->InferAsync(
      std::move(request).value(),
      [pending](Result<seam::v1::InferResponse> result) {
        std::lock_guard<std::mutex> lock(pending->mutex);
        pending->result = std::move(result);
        pending->done_at = SteadyClock::now();
        pending->ready.notify_all();
      },
      options_.deadline);
  return true;
}

void ChunkExecutor::PollPending() {
  if (!pending_ || pending_->delay_steps) return;
  std::lock_guard<std::mutex> lock(pending_->mutex);
  if (pending_->result.has_value()) {
    pending_->delay_steps = static_cast<int>(steps_ - pending_->request_step);
  }
}

Status ChunkExecutor::Install(Result<seam::v1::InferResponse> result, const ChunkRecord& record) {
  if (!result.ok()) return result.status();
  const seam::v1::InferResponse& response = result.value();
  Result<std::vector<float>> actions =
      ReadFloatTensor(response.actions(), "InferResponse.actions", {horizon_, dims_});
  if (!actions.ok()) {
    return InternalError("the server sent a malformed chunk: " + actions.status().message());
  }
  chunk_ = std::move(actions).value();
  chunk_id_ = response.chunk_id();
  row_ = 0;
  ++chunks_received_;

  ChunkRecord done = record;
  done.chunk_id = response.chunk_id();
  done.seed = response.seed();
  done.guidance = response.guidance();
  done.timing = response.timing();
  history_.push_back(std::move(done));
  while (history_.size() > options_.history_limit) history_.pop_front();
  return Status::Ok();
}

Result<std::vector<float>> ChunkExecutor::NextAction(const ObservationProvider& observe) {
  PollPending();
  if (chunk_.empty() || row_ >= execute_steps_) {
    ChunkRecord record;
    record.index = chunks_received_;
    std::optional<Result<seam::v1::InferResponse>> result;
    if (pending_) {
      std::shared_ptr<Pending> pending = std::move(pending_);
      pending_.reset();
      const SteadyClock::time_point wait_start = SteadyClock::now();
      std::unique_lock<std::mutex> lock(pending->mutex);
      const bool was_ready = pending->result.has_value();
      pending->ready.wait(lock, [&pending] { return pending->result.has_value(); });
      record.prefetched = true;
      record.request_step = pending->request_step;
      record.delay_steps =
          pending->delay_steps.value_or(static_cast<int>(steps_ - pending->request_step));
      record.latency_ms = MillisecondsBetween(pending->sent_at, pending->done_at);
      record.blocked_ms = was_ready ? 0.0 : MillisecondsBetween(wait_start, SteadyClock::now());
      result = std::move(*pending->result);
    } else {
      SEAM_ASSIGN_OR_RETURN(const seam::v1::InferRequest request, BuildRequest(observe));
      record.request_step = steps_;
      const SteadyClock::time_point sent = SteadyClock::now();
      result = client_->Infer(request, options_.deadline);
      record.latency_ms = MillisecondsBetween(sent, SteadyClock::now());
      record.blocked_ms = record.latency_ms;
    }
    SEAM_RETURN_IF_ERROR(Install(std::move(*result), record));
  }
  if (options_.prefetch_steps > 0 && !pending_ &&
      row_ == execute_steps_ - options_.prefetch_steps) {
    StartPrefetch(observe);
  }
  const auto begin = chunk_.begin() + static_cast<std::ptrdiff_t>(row_) * dims_;
  std::vector<float> action(begin, begin + dims_);
  ++row_;
  ++steps_;
  return action;
}

}  // namespace seam
