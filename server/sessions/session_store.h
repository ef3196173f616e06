// SessionStore: per-robot server-side state for session mode, the last chunk each robot
// received (in the model's normalized space) and its chunk id.
//
// Contract
// - Start creates an empty session (a given id, or a drawn one). ALREADY_EXISTS for a
//   live id; RESOURCE_EXHAUSTED when the table is full even after evicting idle sessions.
// - Acquire takes a session for one request and returns a lease holding a copy of its
//   last chunk. NOT_FOUND for an unknown (or evicted) id; ABORTED while another request
//   holds it: one robot, one request at a time.
// - A lease gives the session back when destroyed; Commit(chunk) first stores the new
//   chunk. Idle time counts from the last release.
// - EvictIdle removes sessions idle longer than the timeout; it never removes one that a
//   lease holds, so eviction can never pull state from under a running request. Start
//   and Acquire evict lazily too.
// - PinnedModel reads which model version produced the last chunk, so the service can
//   route the next request to it before taking the session (the lease then confirms it).
// - Time comes from an injectable clock so tests never sleep.
// Thread-safety: all methods are safe from any thread; one mutex guards the table, and no
// model work ever runs under it.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "common/status.h"

namespace seam {

struct SessionChunk {
  uint64_t chunk_id = 0;
  int horizon = 0;
  int dims = 0;                      // real action dims
  std::vector<float> actions;        // [horizon, dims], normalized
  std::vector<float> robot_actions;  // the same chunk in robot units, for join telemetry
  // The model version that produced it: the session is pinned to it (docs/model-repository.md).
  std::string model_name;
  int64_t model_version = 0;
};

struct SessionModel {
  std::string name;
  int64_t version = 0;
};

class SessionStore;

class SessionLease {
 public:
  SessionLease(SessionLease&& other) noexcept;
  SessionLease& operator=(SessionLease&&) = delete;
  SessionLease(const SessionLease&) = delete;
  ~SessionLease();

  const std::string& id() const { return id_; }
  // The session's last chunk, absent before its first Infer.
  const std::optional<SessionChunk>& last_chunk() const { return last_chunk_; }
  // Stores `chunk` as the session's last chunk when the lease is released.
  void Commit(SessionChunk chunk) { committed_ = std::move(chunk); }

 private:
  friend class SessionStore;
  SessionLease(SessionStore* store, std::string id, std::optional<SessionChunk> last)
      : store_(store), id_(std::move(id)), last_chunk_(std::move(last)) {}

  SessionStore* store_;
  std::string id_;
  std::optional<SessionChunk> last_chunk_;
  std::optional<SessionChunk> committed_;
};

class SessionStore {
 public:
  using Clock = std::chrono::steady_clock;

  struct Options {
    size_t max_sessions = 4096;
    std::chrono::milliseconds idle_timeout{std::chrono::minutes(10)};
    std::function<Clock::time_point()> now = [] { return Clock::now(); };
  };

  explicit SessionStore(Options options) : options_(std::move(options)) {}

  Result<std::string> Start(const std::string& requested_id);
  Status End(const std::string& id);
  Result<SessionLease> Acquire(const std::string& id);
  // The model version of the session's last chunk, without taking it; absent for an
  // unknown session or one with no chunk yet (Acquire then says what is wrong).
  std::optional<SessionModel> PinnedModel(const std::string& id) const;
  size_t EvictIdle();
  size_t size() const;
  std::chrono::milliseconds idle_timeout() const { return options_.idle_timeout; }

 private:
  friend class SessionLease;
  struct Entry {
    std::optional<SessionChunk> last_chunk;
    bool in_use = false;
    bool ended = false;  // End() while leased: removed at release
    Clock::time_point last_used;
  };

  void Release(const std::string& id, std::optional<SessionChunk> committed);
  size_t EvictIdleLocked(Clock::time_point now);
  std::string DrawId();

  Options options_;
  mutable std::mutex mu_;
  std::unordered_map<std::string, Entry> sessions_;  // guarded by mu_
  uint64_t next_id_ = 0;                             // guarded by mu_
};

}  // namespace seam
