#include "tools/seam_eval/rollout_runner.h"

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <utility>

#include "proto/guidance_methods.h"
#include "client/client_lib/chunk_executor.h"
#include "client/client_lib/tensor_codec.h"
#include "tools/sim/top_view.h"

namespace seam::eval {
namespace {

using SteadyClock = std::chrono::steady_clock;

// SplitMix64's finalizer: consecutive inputs give unrelated outputs, so seeds of
// neighbouring episodes and tasks share no structure.
uint64_t Mix(uint64_t value) {
  value += 0x9e3779b97f4a7c15ULL;
  value = (value ^ (value >> 30)) * 0xbf58476d1ce4e5b9ULL;
  value = (value ^ (value >> 27)) * 0x94d049bb133111ebULL;
  return value ^ (value >> 31);
}

std::string JobName(const PlannedMethod& method, const EpisodeJob& job) {
  const auto& suite = sim::TaskSuite();
  const std::string task = job.task >= 0 && static_cast<size_t>(job.task) < suite.size()
                               ? suite[static_cast<size_t>(job.task)].name
                               : std::to_string(job.task);
  return "method '" + method.spec.key + "', task T" + std::to_string(job.task + 1) + " (" + task + "), episode " +
         std::to_string(job.episode);
}

}  // namespace

PairedSeeds PairedSeedsFor(uint64_t run_seed, int task_index, int episode) {
  const uint64_t base =
      Mix(Mix(run_seed) ^ Mix(static_cast<uint64_t>(task_index) << 32 | static_cast<uint32_t>(episode)));
  return {Mix(base ^ 1), Mix(base ^ 2)};
}

std::string_view GuidanceMethodLabel(seam::v1::GuidanceMethod method) {
  return GuidanceMethodNameOr(method, "unspecified");
}

Result<CameraMode> ParseCameraMode(std::string_view text) {
  if (text == "none") return CameraMode::kNone;
  if (text == "top-view") return CameraMode::kTopView;
  return InvalidArgumentError("camera '" + std::string(text) + "' is not one of: top-view, none");
}

std::string_view CameraModeName(CameraMode mode) { return mode == CameraMode::kNone ? "none" : "top-view"; }

Result<seam::v1::Observation> ObservationFor(const sim::Episode& episode, CameraMode camera,
                                             const seam::v1::ModelMetadata& metadata) {
  seam::v1::Observation observation;
  const sim::State state = episode.state();
  seam::v1::Tensor* tensor = observation.mutable_state();
  tensor->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  tensor->add_shape(sim::kStateDim);
  tensor->set_data(std::string(reinterpret_cast<const char*>(state.data()), state.size() * sizeof(float)));
  observation.set_prompt(episode.task().prompt);
  if (camera == CameraMode::kTopView) {
    if (metadata.cameras_size() == 0) {
      return InvalidArgumentError("the model has no camera for the top view; use --camera none");
    }
    const int size = metadata.image_size();
    if (size < sim::kMinTopViewSize || size > sim::kMaxTopViewSize) {
      return InvalidArgumentError("the model's image_size " + std::to_string(size) + " is outside the top view's [" +
                                  std::to_string(sim::kMinTopViewSize) + ", " + std::to_string(sim::kMaxTopViewSize) +
                                  "]");
    }
    seam::v1::CameraImage* image = observation.add_images();
    image->set_camera(metadata.cameras(0));
    seam::v1::Tensor* pixels = image->mutable_pixels();
    pixels->set_dtype(seam::v1::DATA_TYPE_UINT8);
    pixels->add_shape(size);
    pixels->add_shape(size);
    pixels->add_shape(3);
    std::string* data = pixels->mutable_data();
    data->resize(static_cast<size_t>(size) * size * 3);
    sim::RenderTopView(episode.task(), state, size, reinterpret_cast<uint8_t*>(data->data()));
  }
  return observation;
}

ModelSelector SelectorFor(const PlannedMethod& method, const RolloutOptions& options) {
  ModelSelector model = options.model;
  if (method.model_version != 0) {
    model.model_version = method.model_version;
    model.version_label.clear();
  }
  return model;
}

Result<EpisodeRecord> RunEpisode(PolicyClient* client, const seam::v1::ModelMetadata& metadata,
                                 const PlannedMethod& method, const EpisodeJob& job, const RolloutOptions& options) {
  const auto& suite = sim::TaskSuite();
  if (job.task < 0 || static_cast<size_t>(job.task) >= suite.size()) {
    return InvalidArgumentError("task index " + std::to_string(job.task) + " is not in the suite");
  }
  const sim::TaskSpec& task = suite[static_cast<size_t>(job.task)];
  const SteadyClock::time_point start = SteadyClock::now();

  ChunkExecutorOptions executor_options;
  executor_options.execute_steps = options.execute_steps;
  executor_options.guidance = ToGuidanceParams(method.spec);
  executor_options.base_seed = job.seeds.chunk_seed;
  executor_options.num_steps = options.num_steps;
  executor_options.deadline = options.deadline;
  const ModelSelector model = SelectorFor(method, options);
  executor_options.model = model;
  executor_options.request_id_prefix =
      method.spec.key + "/T" + std::to_string(job.task + 1) + "/" + std::to_string(job.episode) + "/";
  // Temporal ensembling queries every step; keep every record of the episode.
  executor_options.history_limit = static_cast<size_t>(std::max(task.max_steps, 1)) + 8;
  if (method.spec.kind == MethodKind::kActTe) {
    executor_options.execution = ExecutionMode::kTemporalEnsemble;
    executor_options.ensemble_k = method.params.ensemble_k;
  } else {
    executor_options.prefetch_steps = options.delay_steps;
  }
  SEAM_ASSIGN_OR_RETURN(std::unique_ptr<ChunkExecutor> executor,
                        ChunkExecutor::Create(client, metadata, std::move(executor_options)));

  sim::Episode episode(task, job.seeds.sim_seed);
  EpisodeRecord record;
  record.job = job;
  record.actions.reserve(static_cast<size_t>(task.max_steps));
  record.positions.reserve(static_cast<size_t>(task.max_steps) + 1);
  const auto add_position = [&record, &episode] {
    const sim::Vec2 p = episode.position();
    record.positions.push_back({static_cast<float>(p.x), static_cast<float>(p.y)});
  };
  add_position();
  // Refuse a camera the model cannot take before the first request, not inside the loop.
  SEAM_RETURN_IF_ERROR(ObservationFor(episode, options.camera, metadata).status());
  const ObservationProvider observe = [&episode, &options, &metadata]() -> Result<seam::v1::Observation> {
    return ObservationFor(episode, options.camera, metadata);
  };
  while (episode.status() == sim::EpisodeStatus::kRunning) {
    SEAM_ASSIGN_OR_RETURN(const std::vector<float> next, executor->NextAction(observe));
    if (next.size() != static_cast<size_t>(sim::kActionDim)) {
      return InternalError("the executor handed out " + std::to_string(next.size()) +
                           " action dims, the simulator takes " + std::to_string(sim::kActionDim));
    }
    // The simulator ends every episode by task.max_steps; a run past it would never stop.
    if (record.actions.size() > static_cast<size_t>(task.max_steps)) {
      return InternalError("the episode ran past its budget of " + std::to_string(task.max_steps) +
                           " steps without ending");
    }
    sim::Action action;
    std::copy(next.begin(), next.end(), action.begin());
    record.actions.push_back(action);
    episode.Step(action);
    add_position();
  }
  SEAM_RETURN_IF_ERROR(executor->Close());

  const int num_steps = options.num_steps.value_or(metadata.default_num_steps());
  for (const ChunkRecord& chunk : executor->history()) {
    if (model.model_version != 0 && chunk.model_version != model.model_version) {
      return FailedPreconditionError("asked for model version " + std::to_string(model.model_version) + ", but chunk " +
                                     std::to_string(chunk.index) + " came from version " +
                                     std::to_string(chunk.model_version) +
                                     (chunk.model_version == 0 ? " (a server that does not name versions)" : ""));
    }
    QueryRecord query;
    query.request_step = chunk.request_step;
    query.queue_us = chunk.timing.queue_us();
    query.prefix_us = chunk.timing.prefix_us();
    query.denoise_us = chunk.timing.denoise_us();
    query.guidance_us = chunk.timing.guidance_us();
    query.total_us = chunk.timing.total_us();
    query.num_steps = num_steps;
    query.requested = chunk.guidance.requested();
    query.applied = chunk.guidance.applied();
    query.skipped_reason = chunk.guidance.skipped_reason();
    query.inference_delay = chunk.inference_delay;
    query.latency_ms = chunk.latency_ms;
    query.blocked_ms = chunk.blocked_ms;
    query.model_version = chunk.model_version;
    record.queries.push_back(std::move(query));
  }
  record.outcome = episode.status();
  record.steps = episode.steps();
  record.wall_ms = std::chrono::duration<double, std::milli>(SteadyClock::now() - start).count();
  return record;
}

Result<std::vector<EpisodeRecord>> RunRollouts(PolicyClient* client, const seam::v1::ModelMetadata& metadata,
                                               const EvalPlan& plan, const std::vector<EpisodeJob>& jobs,
                                               const RolloutOptions& options, const ProgressCallback& on_done) {
  for (const EpisodeJob& job : jobs) {
    if (job.method >= plan.methods.size()) {
      return InvalidArgumentError("job names method " + std::to_string(job.method) + " of a plan with " +
                                  std::to_string(plan.methods.size()));
    }
  }
  const int total = static_cast<int>(jobs.size());
  const int workers = std::max(1, std::min(options.parallel, std::max(total, 1)));
  std::vector<std::optional<EpisodeRecord>> results(jobs.size());
  std::atomic<size_t> next{0};
  std::atomic<bool> stop{false};
  std::mutex mutex;
  std::condition_variable changed;
  int done = 0;             // guarded by mutex
  int workers_running = 0;  // guarded by mutex
  Status first_error;       // guarded by mutex

  const auto work = [&] {
    while (!stop.load()) {
      const size_t i = next.fetch_add(1);
      if (i >= jobs.size()) break;
      const PlannedMethod& method = plan.methods[jobs[i].method];
      Result<EpisodeRecord> result = RunEpisode(client, MetadataFor(plan, method, metadata), method, jobs[i], options);
      std::lock_guard<std::mutex> lock(mutex);
      if (result.ok()) {
        results[i] = std::move(result).value();
      } else if (first_error.ok()) {
        first_error = result.status().WithContext(JobName(method, jobs[i]));
        stop.store(true);
      }
      ++done;
      changed.notify_all();
    }
    std::lock_guard<std::mutex> lock(mutex);
    --workers_running;
    changed.notify_all();
  };

  std::vector<std::thread> threads;
  {
    std::lock_guard<std::mutex> lock(mutex);
    workers_running = workers;
  }
  for (int w = 0; w < workers; ++w) threads.emplace_back(work);
  {
    std::unique_lock<std::mutex> lock(mutex);
    int reported = 0;
    while (true) {
      changed.wait(lock, [&] { return done != reported || workers_running == 0; });
      if (done != reported) {
        reported = done;
        if (on_done) {
          lock.unlock();
          on_done(reported, total);
          lock.lock();
        }
        continue;
      }
      if (workers_running == 0) break;
    }
  }
  for (std::thread& thread : threads) thread.join();
  if (!first_error.ok()) return first_error;

  std::vector<EpisodeRecord> records;
  records.reserve(results.size());
  for (std::optional<EpisodeRecord>& result : results) records.push_back(std::move(*result));
  return records;
}

std::vector<EpisodeJob> PlanJobs(const EvalPlan& plan, const std::vector<int>& task_indices, uint64_t run_seed) {
  int max_episodes = 0;
  for (const PlannedMethod& method : plan.methods) {
    max_episodes = std::max(max_episodes, method.episodes_per_task);
  }
  std::vector<EpisodeJob> jobs;
  for (int episode = 0; episode < max_episodes; ++episode) {
    for (int task : task_indices) {
      const PairedSeeds seeds = PairedSeedsFor(run_seed, task, episode);
      for (size_t m = 0; m < plan.methods.size(); ++m) {
        if (episode < plan.methods[m].episodes_per_task) jobs.push_back({m, task, episode, seeds});
      }
    }
  }
  return jobs;
}

}  // namespace seam::eval
