#include "client/client_lib/chunk_executor.h"

#include <cmath>
#include <utility>

#include "client/client_lib/tensor_codec.h"

namespace seam {
namespace {

using SteadyClock = std::chrono::steady_clock;

double MillisecondsBetween(SteadyClock::time_point from, SteadyClock::time_point to) {
  return std::chrono::duration<double, std::milli>(to - from).count();
}

Status ValidateExecution(const ChunkExecutorOptions& options, int horizon, int k) {
  if (options.execution == ExecutionMode::kTemporalEnsemble) {
    if (!std::isfinite(options.ensemble_k) || options.ensemble_k < 0.0) {
      return InvalidArgumentError("ensemble_k must be finite and >= 0, got " + std::to_string(options.ensemble_k));
    }
    if (options.mode == ChunkMode::kSession) {
      return InvalidArgumentError(
          "temporal ensembling sends no previous chunk: use ChunkMode::kStateless, not "
          "kSession");
    }
    if (options.prefetch_steps != 0) {
      return InvalidArgumentError(
          "temporal ensembling queries synchronously at every step: prefetch_steps must be "
          "0, got " +
          std::to_string(options.prefetch_steps));
    }
    return Status::Ok();
  }
  const int p = options.prefetch_steps;
  if (p < 0 || p >= k || (p > 0 && k + p > horizon)) {
    return InvalidArgumentError("prefetch_steps must be 0 or in [1, execute_steps = " + std::to_string(k) +
                                ") with execute_steps + prefetch_steps <= horizon = " + std::to_string(horizon) +
                                " (later chunks execute rows [d, d + K)), got " + std::to_string(p));
  }
  return Status::Ok();
}

}  // namespace

Result<std::unique_ptr<ChunkExecutor>> ChunkExecutor::Create(PolicyClient* client,
                                                             const seam::v1::ModelMetadata& metadata,
                                                             ChunkExecutorOptions options) {
  if (client == nullptr) return InvalidArgumentError("ChunkExecutor: client is null");
  const int horizon = metadata.horizon();
  const int dims = metadata.real_action_dim();
  if (horizon <= 0) {
    return InvalidArgumentError("metadata.horizon must be positive, got " + std::to_string(horizon));
  }
  if (dims <= 0) {
    return InvalidArgumentError("metadata.real_action_dim must be positive, got " + std::to_string(dims));
  }
  if (options.execute_steps < 0) {
    return InvalidArgumentError("execute_steps must be >= 0 (0 = the metadata's default), got " +
                                std::to_string(options.execute_steps));
  }
  const int k = options.execute_steps > 0 ? options.execute_steps : metadata.default_execute_steps();
  if (k < 1 || k > horizon) {
    return InvalidArgumentError("execute_steps must be in [1, horizon = " + std::to_string(horizon) + "], got " +
                                std::to_string(k) +
                                (options.execute_steps > 0 ? "" : " (metadata.default_execute_steps)"));
  }
  SEAM_RETURN_IF_ERROR(ValidateExecution(options, horizon, k));
  SEAM_RETURN_IF_ERROR(ValidateModelSelector(options.model).WithContext("ChunkExecutorOptions.model"));
  std::unique_ptr<ChunkExecutor> executor(new ChunkExecutor(client, std::move(options), horizon, dims, k));
  if (executor->options_.mode == ChunkMode::kSession) {
    SEAM_ASSIGN_OR_RETURN(const seam::v1::StartSessionResponse started,
                          client->StartSession(executor->options_.session_id, executor->options_.deadline));
    if (started.session_id().empty()) {
      return InternalError("StartSessionResponse.session_id: the server returned no id");
    }
    executor->session_id_ = started.session_id();
    executor->session_open_ = true;
  }
  return executor;
}

ChunkExecutor::ChunkExecutor(PolicyClient* client, ChunkExecutorOptions options, int horizon, int dims,
                             int execute_steps)
    : client_(client), options_(std::move(options)), horizon_(horizon), dims_(dims), execute_steps_(execute_steps) {}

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

Result<seam::v1::InferRequest> ChunkExecutor::BuildRequest(const ObservationProvider& observe,
                                                           int inference_delay) const {
  SEAM_ASSIGN_OR_RETURN(seam::v1::Observation observation, observe());
  seam::v1::InferRequest request;
  *request.mutable_observation() = std::move(observation);
  const bool chunked = options_.execution == ExecutionMode::kChunked;
  const bool have_chunk = chunked && !chunk_.empty();
  if (chunked && options_.mode == ChunkMode::kStateless) {
    // From the row about to run: the new chunk's row 0 is this observation's step, and
    // the tail must be in the same frame for the server to join them.
    const int tail_rows = horizon_ - row_;
    if (have_chunk && tail_rows > 0) {
      const size_t offset = static_cast<size_t>(row_) * static_cast<size_t>(dims_);
      const std::vector<int64_t> shape = {tail_rows, dims_};
      SEAM_ASSIGN_OR_RETURN(
          *request.mutable_previous_tail(),
          MakeFloatTensor(chunk_.data() + offset, chunk_.size() - offset, shape, "InferRequest.previous_tail"));
    }
  } else if (chunked) {
    // The server cuts the tail at executed_actions, so this puts it in the same frame.
    seam::v1::SessionProgress* session = request.mutable_session();
    session->set_session_id(session_id_);
    session->set_chunk_id(have_chunk ? chunk_id_ : 0);
    session->set_executed_actions(have_chunk ? row_ : 0);
  }
  if (inference_delay > 0) request.set_inference_delay(inference_delay);
  *request.mutable_guidance() = options_.guidance;
  ApplyModelSelector(options_.model, &request);
  if (options_.base_seed) request.set_seed(*options_.base_seed + chunks_received_);
  if (options_.num_steps) request.set_num_steps(*options_.num_steps);
  request.set_request_id(options_.request_id_prefix + std::to_string(chunks_received_));
  return request;
}

bool ChunkExecutor::StartPrefetch(const ObservationProvider& observe) {
  const int delay = options_.prefetch_steps;
  Result<seam::v1::InferRequest> request = BuildRequest(observe, delay);
  if (!request.ok()) return false;
  auto pending = std::make_shared<Pending>();
  pending->sent_at = SteadyClock::now();
  pending->request_step = steps_;
  pending->inference_delay = delay;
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

Result<std::vector<float>> ChunkExecutor::DecodeChunk(const Result<seam::v1::InferResponse>& result) const {
  if (!result.ok()) return result.status();
  Result<std::vector<float>> actions =
      ReadFloatTensor(result.value().actions(), "InferResponse.actions", {horizon_, dims_});
  if (!actions.ok()) {
    return InternalError("the server sent a malformed chunk: " + actions.status().message());
  }
  return actions;
}

void ChunkExecutor::Record(ChunkRecord record, const seam::v1::InferResponse& response) {
  record.chunk_id = response.chunk_id();
  record.seed = response.seed();
  record.guidance = response.guidance();
  record.timing = response.timing();
  record.model_name = response.model_name();
  record.model_version = response.model_version();
  history_.push_back(std::move(record));
  while (history_.size() > options_.history_limit) history_.pop_front();
}

Status ChunkExecutor::Install(Result<seam::v1::InferResponse> result, const ChunkRecord& record, int start_row) {
  SEAM_ASSIGN_OR_RETURN(std::vector<float> actions, DecodeChunk(result));
  chunk_ = std::move(actions);
  chunk_id_ = result.value().chunk_id();
  row_ = start_row;
  end_row_ = start_row + execute_steps_;
  ++chunks_received_;
  Record(record, result.value());
  return Status::Ok();
}

Result<std::vector<float>> ChunkExecutor::NextAction(const ObservationProvider& observe) {
  if (options_.execution == ExecutionMode::kTemporalEnsemble) return NextEnsembledAction(observe);
  return NextChunkedAction(observe);
}

Result<std::vector<float>> ChunkExecutor::NextChunkedAction(const ObservationProvider& observe) {
  PollPending();
  if (chunk_.empty() || row_ >= end_row_) {
    ChunkRecord record;
    record.index = chunks_received_;
    if (pending_) {
      std::shared_ptr<Pending> pending = std::move(pending_);
      pending_.reset();
      const SteadyClock::time_point wait_start = SteadyClock::now();
      std::unique_lock<std::mutex> lock(pending->mutex);
      const bool was_ready = pending->result.has_value();
      pending->ready.wait(lock, [&pending] { return pending->result.has_value(); });
      record.prefetched = true;
      record.request_step = pending->request_step;
      record.inference_delay = pending->inference_delay;
      record.delay_steps = pending->delay_steps.value_or(static_cast<int>(steps_ - pending->request_step));
      record.latency_ms = MillisecondsBetween(pending->sent_at, pending->done_at);
      record.blocked_ms = was_ready ? 0.0 : MillisecondsBetween(wait_start, SteadyClock::now());
      // The d rows it stands in for have just run from the current chunk.
      SEAM_RETURN_IF_ERROR(Install(std::move(*pending->result), record, pending->inference_delay));
    } else {
      SEAM_ASSIGN_OR_RETURN(const seam::v1::InferRequest request, BuildRequest(observe, 0));
      record.request_step = steps_;
      const SteadyClock::time_point sent = SteadyClock::now();
      Result<seam::v1::InferResponse> result = client_->Infer(request, options_.deadline);
      record.latency_ms = MillisecondsBetween(sent, SteadyClock::now());
      record.blocked_ms = record.latency_ms;
      SEAM_RETURN_IF_ERROR(Install(std::move(result), record, 0));
    }
  }
  if (options_.prefetch_steps > 0 && !pending_ && row_ == end_row_ - options_.prefetch_steps) {
    StartPrefetch(observe);
  }
  const auto begin = chunk_.begin() + static_cast<std::ptrdiff_t>(row_) * dims_;
  std::vector<float> action(begin, begin + dims_);
  ++row_;
  ++steps_;
  return action;
}

Result<std::vector<float>> ChunkExecutor::NextEnsembledAction(const ObservationProvider& observe) {
  SEAM_ASSIGN_OR_RETURN(const seam::v1::InferRequest request, BuildRequest(observe, 0));
  ChunkRecord record;
  record.index = chunks_received_;
  record.request_step = steps_;
  const SteadyClock::time_point sent = SteadyClock::now();
  Result<seam::v1::InferResponse> result = client_->Infer(request, options_.deadline);
  record.latency_ms = MillisecondsBetween(sent, SteadyClock::now());
  record.blocked_ms = record.latency_ms;
  SEAM_ASSIGN_OR_RETURN(std::vector<float> actions, DecodeChunk(result));
  ++chunks_received_;
  Record(record, result.value());
  chunk_ = actions;
  chunk_id_ = result.value().chunk_id();
  row_ = 1;
  predictions_.push_back(Prediction{steps_, std::move(actions)});

  // Coverage comes from the step range alone, so any value, 0.0 included, counts. The
  // weights follow the deque's order, oldest first, as ACT defines i.
  std::vector<double> sum(static_cast<size_t>(dims_), 0.0);
  double total_weight = 0.0;
  int i = 0;
  for (const Prediction& prediction : predictions_) {
    const int64_t row = steps_ - prediction.start_step;
    if (row < 0 || row >= horizon_) continue;
    const double weight = std::exp(-options_.ensemble_k * static_cast<double>(i));
    ++i;
    total_weight += weight;
    const size_t offset = static_cast<size_t>(row) * static_cast<size_t>(dims_);
    for (size_t d = 0; d < sum.size(); ++d) {
      sum[d] += weight * static_cast<double>(prediction.actions[offset + d]);
    }
  }
  std::vector<float> action(sum.size());
  for (size_t d = 0; d < sum.size(); ++d) action[d] = static_cast<float>(sum[d] / total_weight);
  ++steps_;
  // Bounded memory: a prediction whose last step has passed can never be used again.
  while (!predictions_.empty() && predictions_.front().start_step + horizon_ <= steps_) {
    predictions_.pop_front();
  }
  return action;
}

}  // namespace seam
