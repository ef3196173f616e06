// ChunkExecutor: the robot-loop helper. It turns action chunks from the server into one
// action per control step, and tells the server how the previous chunk was used so that
// SEAM can join the new chunk to it.
//
// Contract
// - Chunks: each response is float32 [H, real_action_dim] in robot units. The executor
//   hands out its first K rows (K = execute_steps, default ModelMetadata's
//   default_execute_steps), one per NextAction, in order. When K actions of the current
//   chunk are used (or there is none yet), the next NextAction asks the observation
//   provider for the current observation and requests a new chunk.
// - What the request carries about the previous chunk:
//   stateless mode: previous_tail = rows K..H−1 of the previous chunk ([H−K, dims], robot
//     units), which any replica can use; nothing for the first chunk or when K = H.
//   session mode: Create starts a session (StartSession); each request carries
//     {session_id, chunk_id of the previous chunk, executed_actions = K}. The first request
//     carries chunk_id 0 and executed_actions 0: the session has no chunk yet.
// - Seeds: chunk i (counting from 0) is requested with seed base_seed + i, so a run is
//   reproducible on any replica; without a base seed the server draws them.
// - Prefetch (prefetch_steps p in [1, K]): once K − p actions of the current chunk are
//   handed out, the next request starts asynchronously, for the observation at that step,
//   so it can arrive before the chunk runs out. The executed count it reports is still K:
//   the executor always hands out exactly K actions per chunk, so that is how far the robot
//   will have got when the new chunk takes over. If the response is late, the NextAction
//   that needs it blocks until it arrives. Each chunk's measured delay is recorded, in
//   control steps (actions handed out between sending the request and first seeing its
//   response), with the time spent blocked; nothing compensates for it yet.
// - Errors: a failed request (or the provider's error) is returned from NextAction; nothing
//   is handed out and the next NextAction requests again (same seed, same tail). A
//   response of the wrong shape is INTERNAL naming "InferResponse.actions". If the
//   provider fails when a prefetch should start, the executor goes on with the current
//   chunk and requests synchronously when it runs out.
// Thread-safety: not thread-safe; drive one executor from one thread (the control loop).
// The async completion touches only internal state behind a mutex.
// Blocking: NextAction blocks for a synchronous request, or for a late prefetched one, up
// to the request deadline. Create blocks on StartSession in session mode; Close (and the
// destructor) wait for an in-flight request and block on EndSession.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "client/client_lib/policy_client.h"
#include "seam/v1/policy.pb.h"
#include "server/common/status.h"

namespace seam {

enum class ChunkMode { kStateless, kSession };

// Builds the observation for the current control step (called only when a request is
// about to be sent).
using ObservationProvider = std::function<Result<seam::v1::Observation>()>;

struct ChunkExecutorOptions {
  ChunkMode mode = ChunkMode::kStateless;
  int execute_steps = 0;              // K; 0 = ModelMetadata.default_execute_steps
  seam::v1::GuidanceParams guidance;  // sent with every request (method, λ, M, dims)
  std::optional<uint64_t> base_seed = 0;  // chunk i gets base_seed + i; nullopt: server draws
  std::optional<int> num_steps;           // Euler steps; unset: the server's default
  int prefetch_steps = 0;                 // p; 0 = no prefetch
  std::optional<std::chrono::milliseconds> deadline;  // per request; unset: the client's
  std::string session_id;  // session mode: the id to ask for; empty = the server draws one
  std::string request_id_prefix = "chunk-";  // request_id = prefix + chunk index
  size_t history_limit = 4096;               // ChunkRecords kept (oldest dropped)
};

// What happened to one received chunk.
struct ChunkRecord {
  uint64_t index = 0;     // 0, 1, 2, ... in this executor
  uint64_t chunk_id = 0;  // the server's
  uint64_t seed = 0;      // the seed the server used
  int64_t request_step = 0;  // actions handed out in total when the request was sent
  bool prefetched = false;
  int delay_steps = 0;       // actions handed out while the request was in flight
  double latency_ms = 0.0;   // send to response, client-side
  double blocked_ms = 0.0;   // how long NextAction waited for it
  seam::v1::GuidanceReport guidance;
  seam::v1::ServerTiming timing;
};

class ChunkExecutor {
 public:
  // `client` must outlive the executor. `metadata` is the server's (GetMetadata): H, the
  // real action dims and the default K come from it. INVALID_ARGUMENT for K outside [1, H],
  // p outside [0, K], or metadata without a horizon or dims; session mode: StartSession's
  // error.
  static Result<std::unique_ptr<ChunkExecutor>> Create(PolicyClient* client,
                                                       const seam::v1::ModelMetadata& metadata,
                                                       ChunkExecutorOptions options);
  ~ChunkExecutor();
  ChunkExecutor(const ChunkExecutor&) = delete;
  ChunkExecutor& operator=(const ChunkExecutor&) = delete;

  // The next action, [real_action_dim] floats in robot units.
  Result<std::vector<float>> NextAction(const ObservationProvider& observe);

  // Waits for an in-flight request and ends the session (session mode). Idempotent; the
  // destructor calls it and drops its error.
  Status Close();

  int horizon() const { return horizon_; }
  int execute_steps() const { return execute_steps_; }
  int action_dims() const { return dims_; }
  const std::string& session_id() const { return session_id_; }
  int64_t steps() const { return steps_; }  // actions handed out so far
  // The chunk being executed, [H, dims] row-major; empty before the first.
  const std::vector<float>& current_chunk() const { return chunk_; }
  int current_row() const { return row_; }
  const std::deque<ChunkRecord>& history() const { return history_; }

 private:
  // The state an async request shares with its completion callback.
  struct Pending {
    std::mutex mutex;
    std::condition_variable ready;
    std::optional<Result<seam::v1::InferResponse>> result;  // guarded by mutex
    std::chrono::steady_clock::time_point done_at;          // guarded by mutex
    std::chrono::steady_clock::time_point sent_at;
    int64_t request_step = 0;
    std::optional<int> delay_steps;  // set when first seen complete
  };

  ChunkExecutor(PolicyClient* client, ChunkExecutorOptions options, int horizon, int dims,
                int execute_steps);

  Result<seam::v1::InferRequest> BuildRequest(const ObservationProvider& observe) const;
  // Starts the next request asynchronously; false (and no request) if the provider failed.
  bool StartPrefetch(const ObservationProvider& observe);
  // Polls the in-flight request without blocking, recording when it was first seen done.
  void PollPending();
  Status Install(Result<seam::v1::InferResponse> result, const ChunkRecord& record);

  PolicyClient* client_;
  ChunkExecutorOptions options_;
  int horizon_;
  int dims_;
  int execute_steps_;
  std::string session_id_;
  bool session_open_ = false;

  std::vector<float> chunk_;  // [H, dims] of the current chunk
  uint64_t chunk_id_ = 0;     // the current chunk's server id, 0 before the first
  int row_ = 0;               // next row to hand out
  uint64_t chunks_received_ = 0;
  int64_t steps_ = 0;
  std::shared_ptr<Pending> pending_;  // the prefetched request, if any
  std::deque<ChunkRecord> history_;
};

}  // namespace seam
