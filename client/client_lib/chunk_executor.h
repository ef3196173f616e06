// ChunkExecutor: the robot-loop helper. It turns action chunks from the server into one
// action per control step, and tells the server how the previous chunk was used so that
// SEAM (or RTC) can join the new chunk to it.
//
// Contract
// - Chunks: each response is float32 [H, real_action_dim] in robot units. A chunk's row j
//   is meant for the control step at which its observation was taken plus j.
// - Execution modes (ChunkExecutorOptions::execution):
//   kChunked (default): the executor hands out K rows of each chunk (K = execute_steps,
//     default ModelMetadata's default_execute_steps), one per NextAction, then switches to
//     the next chunk. Synchronous unless prefetch_steps > 0 (see "Asynchronous execution").
//   kTemporalEnsemble (ACT, Zhao et al. 2023): see "Temporal ensembling".
// - What a chunked request carries about the previous chunk, with r = the previous chunk's
//   row for the step at which the new observation is taken (r = K when synchronous):
//   stateless mode: previous_tail = rows r..H−1 of the previous chunk ([H−r, dims], robot
//     units), so the tail's row 0 is the new observation's step; nothing for the first
//     chunk or when r = H.
//   session mode: Create starts a session (StartSession); each request carries
//     {session_id, chunk_id of the previous chunk, executed_actions = r}: the server cuts
//     the same tail, rows r..H−1, from the chunk it kept. The first request carries
//     chunk_id 0 and executed_actions 0: the session has no chunk yet.
//   Both modes send inference_delay = d only when d > 0 (asynchronous execution).
// - Seeds: request i (counting from 0) is sent with seed base_seed + i, so a run is
//   reproducible on any replica, and a request lost with a replica that died is retried
//   on another (retry_policy.h); without a base seed the server draws them, and such a
//   request is not retried.
// - Synchronous (prefetch_steps = 0): when K rows of the current chunk are used (or there
//   is none yet), NextAction takes the current observation, requests a chunk, blocks for
//   it and executes its rows [0, K). d = 0; the tail is rows K..H−1.
// - Asynchronous execution (prefetch_steps = p = d in [1, K), and K + d <= H): the next
//   request is sent while the current chunk keeps running, and the new chunk is joined
//   where both chunks' time frames agree. The first chunk executes rows [0, K) and every
//   later chunk rows [d, d + K), so each chunk still supplies K actions and chunk switches
//   stay K steps apart. The request for chunk n+1 is sent when d of chunk n's K actions
//   remain, i.e. just before chunk n's row r = end − d (end = K for the first chunk, d + K
//   after) is handed out, with the observation of that step, previous_tail = chunk n rows
//   r..H−1 (executed_actions = r in session mode) and inference_delay = d: chunk n's rows
//   r..r+d−1 are executed while the request is in flight, and they stand where chunk n+1's
//   rows 0..d−1 would. After those d actions the executor switches to chunk n+1 at row d.
//   Timeline, K = 4, d = 2: the row of each chunk executed at each step (* = a request
//   sent with that step's observation, which is the new chunk's row 0):
//       step      0   1   2*  3   4   5   6*  7   8   9   10* 11
//       chunk 0   0   1   2   3                                      sends rows 2..H−1
//       chunk 1                   2   3   4   5                      sends rows 4..H−1
//       chunk 2                                   2   3   4   5      sends rows 4..H−1
//   d is exact, not an estimate: the executor decides when to switch, whatever the
//   latency. An early response waits; a late one makes the NextAction at the switch block
//   until it arrives (the robot waits), and the wait is recorded. Each chunk's record
//   holds the d sent, the latency in control steps (actions handed out between sending
//   the request and first seeing its response; at most d) and the time blocked.
//   If the provider fails when a request should start, or an asynchronous request fails
//   (its error is returned by the NextAction at the switch), the executor falls back to a
//   synchronous request once the current chunk's K actions are used (d = 0, tail from the
//   row after the last one executed) and resumes the schedule from the chunk it returns.
//   There is no uncompensated prefetch: switching to the new chunk's row 0 would run
//   every chunk d steps late. With baseline guidance this schedule is the RTC paper's
//   naive asynchronous execution; RTC and SEAM use d to join the chunks.
// - Temporal ensembling: NextAction queries the server at every control step with that
//   step's observation and no previous-chunk information (guidance as given, normally
//   baseline). Every chunk's predictions are kept: a chunk received at step s predicts
//   steps s..s+H−1. The action for step t is Σ_i w_i·a_i over the n predictions covering t,
//   ordered oldest first (i = 0 the oldest), w_i = exp(−k·i) / Σ_j exp(−k·j), k =
//   ensemble_k >= 0 (0.01 by default; k = 0 is a plain mean). Coverage is decided by the
//   step range a prediction was made for, never by its value: an action of exactly 0.0 is
//   averaged like any other (the original ACT code took 0 for "missing"). Predictions that
//   cover no future step are dropped, so at most H − 1 chunks are held between steps.
//   The average is taken in robot units; that equals averaging in the model's normalized
//   space because the server's quantile unnormalization is an affine map per dimension
//   (y ↦ (y + 1)/2·(q99 − q01) + q01) and a convex combination commutes with an affine
//   map (up to float rounding). Every query is recorded in history. K is not used.
//   Session mode and prefetch_steps > 0 are refused (INVALID_ARGUMENT): the requests
//   carry no previous chunk and ACT queries synchronously.
// - Model: every request carries options.model (name, version or label); each record says
//   which model and version answered. An invalid selector is INVALID_ARGUMENT from Create.
// - Errors: a failed request (or the provider's error) is returned from NextAction; nothing
//   is handed out and the next NextAction requests again (same seed, same tail). A
//   response of the wrong shape is INTERNAL naming "InferResponse.actions".
// Thread-safety: not thread-safe; drive one executor from one thread (the control loop).
// The async completion touches only internal state behind a mutex.
// Blocking: NextAction blocks for a synchronous request (every step in temporal
// ensembling), or for a late asynchronous one, up to the request deadline. Create blocks
// on StartSession in session mode; Close (and the destructor) wait for an in-flight
// request and block on EndSession.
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

#include "client/client_lib/model_selector.h"
#include "client/client_lib/policy_client.h"
#include "seam/v1/policy.pb.h"
#include "common/status.h"

namespace seam {

enum class ChunkMode { kStateless, kSession };

// How received chunks become actions (see the contract above).
enum class ExecutionMode { kChunked, kTemporalEnsemble };

// Builds the observation for the current control step (called only when a request is
// about to be sent).
using ObservationProvider = std::function<Result<seam::v1::Observation>()>;

struct ChunkExecutorOptions {
  ChunkMode mode = ChunkMode::kStateless;
  int execute_steps = 0;                              // K; 0 = ModelMetadata.default_execute_steps
  seam::v1::GuidanceParams guidance;                  // sent with every request (method, λ, M, dims, ...)
  std::optional<uint64_t> base_seed = 0;              // request i gets base_seed + i; nullopt: server draws
  std::optional<int> num_steps;                       // Euler steps; unset: the server's default
  std::optional<std::chrono::milliseconds> deadline;  // per request; unset: the client's
  std::string session_id;                             // session mode: the id to ask for; empty = the server draws one
  std::string request_id_prefix = "chunk-";           // request_id = prefix + request index
  size_t history_limit = 4096;                        // ChunkRecords kept (oldest dropped)
  ExecutionMode execution = ExecutionMode::kChunked;
  double ensemble_k = 0.01;  // temporal ensembling: w_i = exp(−k·i), i = 0 the oldest; k >= 0
  int prefetch_steps = 0;    // kChunked: p = d in [1, K) with K + d <= H; 0 = synchronous
  // Which model and version answers, sent with every request (model_selector.h); the
  // default is the server's default model. `metadata` given to Create must be that one's.
  ModelSelector model;
};

// What happened to one received chunk (in temporal ensembling: to one query).
struct ChunkRecord {
  uint64_t index = 0;        // 0, 1, 2, ... in this executor
  uint64_t chunk_id = 0;     // the server's
  uint64_t seed = 0;         // the seed the server used
  int64_t request_step = 0;  // actions handed out when the request was sent: the step of
                             // its observation, which is the chunk's row 0
  bool prefetched = false;   // sent asynchronously, while the previous chunk ran
  int inference_delay = 0;   // d sent: rows 0..d−1 of this chunk are never executed
  int delay_steps = 0;       // actions handed out while the request was in flight (<= d)
  double latency_ms = 0.0;   // send to response, client-side
  double blocked_ms = 0.0;   // how long NextAction waited for it (the robot's stall)
  seam::v1::GuidanceReport guidance;
  seam::v1::ServerTiming timing;
  std::string model_name;     // which model answered (InferResponse.model_name)
  int64_t model_version = 0;  // and which version of it (0: a server that does not say)
};

class ChunkExecutor {
 public:
  // `client` must outlive the executor. `metadata` is the server's (GetMetadata): H, the
  // real action dims and the default K come from it. INVALID_ARGUMENT for K outside [1, H],
  // p outside [0, K) or K + p > H, a negative or non-finite ensemble_k, temporal
  // ensembling with session mode or p > 0, metadata without a horizon or dims, or an
  // invalid options.model; session mode: StartSession's error.
  static Result<std::unique_ptr<ChunkExecutor>> Create(PolicyClient* client, const seam::v1::ModelMetadata& metadata,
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
  // kChunked: the chunk being executed, [H, dims] row-major, and the next row to hand out;
  // kTemporalEnsemble: the newest prediction, and 1 once its row 0 has been averaged in.
  // Empty before the first chunk.
  const std::vector<float>& current_chunk() const { return chunk_; }
  int current_row() const { return row_; }
  // Temporal ensembling: the predictions held (at most H − 1 between steps).
  size_t ensemble_size() const { return predictions_.size(); }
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
    int inference_delay = 0;
    std::optional<int> delay_steps;  // set when first seen complete
  };

  // One received chunk in temporal ensembling: the prediction for steps
  // start_step..start_step + H − 1.
  struct Prediction {
    int64_t start_step = 0;
    std::vector<float> actions;  // [H, dims]
  };

  ChunkExecutor(PolicyClient* client, ChunkExecutorOptions options, int horizon, int dims, int execute_steps);

  // A request for the current observation. Chunked: the tail starts at row_, the row about
  // to be handed out; `inference_delay` rows of the current chunk will still run.
  Result<seam::v1::InferRequest> BuildRequest(const ObservationProvider& observe, int inference_delay) const;
  // Starts the next request asynchronously; false (and no request) if the provider failed.
  bool StartPrefetch(const ObservationProvider& observe);
  // Polls the in-flight request without blocking, recording when it was first seen done.
  void PollPending();
  // The response's actions, [H, dims], or INTERNAL for a malformed chunk.
  Result<std::vector<float>> DecodeChunk(const Result<seam::v1::InferResponse>& result) const;
  void Record(ChunkRecord record, const seam::v1::InferResponse& response);
  // Makes the response the current chunk, executed from `start_row` for K rows.
  Status Install(Result<seam::v1::InferResponse> result, const ChunkRecord& record, int start_row);
  Result<std::vector<float>> NextChunkedAction(const ObservationProvider& observe);
  Result<std::vector<float>> NextEnsembledAction(const ObservationProvider& observe);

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
  int end_row_ = 0;           // the switch: the row after the current chunk's K-th action
  uint64_t chunks_received_ = 0;
  int64_t steps_ = 0;
  std::shared_ptr<Pending> pending_;    // the asynchronous request, if any
  std::deque<Prediction> predictions_;  // temporal ensembling, oldest first
  std::deque<ChunkRecord> history_;
};

}  // namespace seam
