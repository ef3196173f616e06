// Closed-loop rollouts for seam-eval: one simulator episode per (method, task, episode),
// driven through a running seam-server by a ChunkExecutor, several episodes in flight.
//
// Contract
// - Paired seeds: PairedSeedsFor(run_seed, task, episode) depends on nothing else, so
//   episode e of task k starts from the same simulator state and draws the same chunk
//   noise (chunk i of the episode gets seed chunk_seed + i) under every method.
// - One episode: Episode(task, sim_seed); each control step the executor's next action is
//   applied with Episode::Step until the episode ends (success, a failure, or the task's
//   step budget). The observation is state = Episode::state() as float32 [kStateDim],
//   prompt = the task's prompt, and with CameraMode::kTopView the simulator's top view
//   (sim/top_view.h) as raw uint8 pixels [S, S, 3] for the model's first camera, S = the
//   metadata's image_size, so the server copies rather than resamples it: the bytes the
//   policy was trained on. kNone sends no image (the camera is masked).
// - Each episode gets its own ChunkExecutor (stateless mode): K = execute_steps (0 = the
//   metadata's default), N = num_steps (unset = the server's), asynchronous with
//   prefetch_steps = delay_steps when delay_steps > 0, temporal ensembling for act-te.
// - Model: every request names options.model (model_selector.h); a row pinned to a version
//   (PlannedMethod::model_version, --model-versions) names that version instead, and runs
//   against that version's metadata (MetadataFor). When a request names a version, a reply
//   from another one fails the episode (FAILED_PRECONDITION naming both): a comparison of
//   checkpoints must not quietly compare one with itself.
// - Recorded per episode: outcome, steps, the executed actions [T, kActionDim], the
//   effector positions [T + 1, 2] (start included), and per query what the server reported
//   (timing, guidance applied or why it was skipped, d, the version that answered).
// - RunRollouts runs the jobs on `parallel` threads sharing one PolicyClient; results come
//   back in job order. The first failed episode (an RPC error, an executor error) stops
//   new episodes from starting; episodes in flight finish, then its Status is returned,
//   naming the method, task and episode.
// Thread-safety: RunEpisode is safe to call concurrently with distinct jobs (PolicyClient is
// thread-safe; each call owns its executor and episode). `on_done` is called on the
// calling thread of RunRollouts only.
// Blocking: both block for their episodes' requests, each up to `deadline` per request.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "client/client_lib/model_selector.h"
#include "client/client_lib/policy_client.h"
#include "tools/sim/bifurcation_sim.h"
#include "tools/seam_eval/method_spec.h"
#include "seam/v1/policy.pb.h"
#include "common/status.h"

namespace seam::eval {

enum class CameraMode { kNone, kTopView };

// "none" / "top-view"; INVALID_ARGUMENT naming both otherwise.
Result<CameraMode> ParseCameraMode(std::string_view text);
std::string_view CameraModeName(CameraMode mode);

struct PairedSeeds {
  uint64_t sim_seed = 0;    // Episode(task, sim_seed)
  uint64_t chunk_seed = 0;  // ChunkExecutorOptions::base_seed
};

PairedSeeds PairedSeedsFor(uint64_t run_seed, int task_index, int episode);

// The request observation of `episode` now (see the contract). INVALID_ARGUMENT when a top
// view is asked of a model without cameras or with an image_size the camera cannot draw.
Result<seam::v1::Observation> ObservationFor(const sim::Episode& episode, CameraMode camera,
                                             const seam::v1::ModelMetadata& metadata);

struct RolloutOptions {
  CameraMode camera = CameraMode::kTopView;
  int execute_steps = 0;                              // K; 0 = ModelMetadata.default_execute_steps
  std::optional<int> num_steps;                       // N; unset = the server's default
  int delay_steps = 0;                                // d: asynchronous, delay-compensated; 0 = synchronous
  std::optional<std::chrono::milliseconds> deadline;  // per request
  int parallel = 1;                                   // episodes in flight
  ModelSelector model;                                // which model answers; a pinned row's version overrides
};

// What a row's requests name: options.model, or its pinned version (with no label).
ModelSelector SelectorFor(const PlannedMethod& method, const RolloutOptions& options);

struct EpisodeJob {
  size_t method = 0;  // index into the plan's methods
  int task = 0;       // sim::TaskSpec::index
  int episode = 0;    // 0-based within the task
  PairedSeeds seeds;
};

// What the server said about one query (ChunkRecord, flattened).
struct QueryRecord {
  int64_t request_step = 0;  // the control step whose observation was sent
  int64_t queue_us = 0;
  int64_t prefix_us = 0;
  int64_t denoise_us = 0;
  int64_t guidance_us = 0;
  int64_t total_us = 0;
  int num_steps = 0;  // N the query ran with (as requested: ChunkRecord has no echo)
  seam::v1::GuidanceMethod requested = seam::v1::GUIDANCE_METHOD_UNSPECIFIED;
  seam::v1::GuidanceMethod applied = seam::v1::GUIDANCE_METHOD_UNSPECIFIED;
  std::string skipped_reason;
  int inference_delay = 0;    // d sent
  double latency_ms = 0.0;    // client round trip
  double blocked_ms = 0.0;    // how long the control loop waited for it
  int64_t model_version = 0;  // the version that answered (0: a server that does not say)
};

struct EpisodeRecord {
  EpisodeJob job;
  sim::EpisodeStatus outcome = sim::EpisodeStatus::kRunning;
  int steps = 0;
  std::vector<sim::Action> actions;             // [steps]
  std::vector<std::array<float, 2>> positions;  // [steps + 1], start first
  std::vector<QueryRecord> queries;
  double wall_ms = 0.0;
};

// "baseline", "seam", ... for a server GuidanceMethod; "unspecified" for 0.
std::string_view GuidanceMethodLabel(seam::v1::GuidanceMethod method);

seam::v1::Observation ObservationFor(const sim::Episode& episode);

// `metadata` is the row's (MetadataFor).
Result<EpisodeRecord> RunEpisode(PolicyClient* client, const seam::v1::ModelMetadata& metadata,
                                 const PlannedMethod& method, const EpisodeJob& job, const RolloutOptions& options);

// Called after each finished episode with (finished, total).
using ProgressCallback = std::function<void(int done, int total)>;

// `metadata` is the run's: rows pinned to a version use plan.version_metadata's instead.
Result<std::vector<EpisodeRecord>> RunRollouts(PolicyClient* client, const seam::v1::ModelMetadata& metadata,
                                               const EvalPlan& plan, const std::vector<EpisodeJob>& jobs,
                                               const RolloutOptions& options, const ProgressCallback& on_done = {});

// Every (method, task, episode) of the plan, episode-major so that a partial run covers
// every task and method, and the methods of one paired episode run close together in time
// (under the same machine load, which matters for the timing columns).
std::vector<EpisodeJob> PlanJobs(const EvalPlan& plan, const std::vector<int>& task_indices, uint64_t run_seed);

}  // namespace seam::eval
