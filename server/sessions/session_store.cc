#include "server/sessions/session_store.h"

#include <random>

namespace seam {

SessionLease::SessionLease(SessionLease&& other) noexcept
    : store_(other.store_),
      id_(std::move(other.id_)),
      last_chunk_(std::move(other.last_chunk_)),
      committed_(std::move(other.committed_)) {
  other.store_ = nullptr;
}

SessionLease::~SessionLease() {
  if (store_) store_->Release(id_, std::move(committed_));
}

std::string SessionStore::DrawId() {
  // Unguessable enough that one robot cannot stumble onto another's session by counting.
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  char text[40];
  std::snprintf(text, sizeof(text), "s-%016llx-%llu", static_cast<unsigned long long>(rng()),
                static_cast<unsigned long long>(++next_id_));
  return text;
}

size_t SessionStore::EvictIdleLocked(Clock::time_point now) {
  size_t evicted = 0;
  for (auto it = sessions_.begin(); it != sessions_.end();) {
    const Entry& e = it->second;
    if (!e.in_use && now - e.last_used > options_.idle_timeout) {
      it = sessions_.erase(it);
      ++evicted;
    } else {
      ++it;
    }
  }
  return evicted;
}

Result<std::string> SessionStore::Start(const std::string& requested_id) {
  std::lock_guard<std::mutex> lock(mu_);
  const Clock::time_point now = options_.now();
  if (requested_id.size() > 128) return InvalidArgumentError("session_id is longer than 128 characters");
  std::string id = requested_id.empty() ? DrawId() : requested_id;
  if (sessions_.count(id) != 0) return Status(StatusCode::kAlreadyExists, "session '" + id + "' already exists");
  if (sessions_.size() >= options_.max_sessions && EvictIdleLocked(now) == 0) {
    return ResourceExhaustedError("session table is full (" + std::to_string(options_.max_sessions) +
                                  " live sessions); end unused sessions or use stateless requests");
  }
  sessions_[id] = Entry{std::nullopt, false, false, now};
  return id;
}

Status SessionStore::End(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = sessions_.find(id);
  if (it == sessions_.end() || it->second.ended) return NotFoundError("session '" + id + "' is unknown");
  if (it->second.in_use) {
    it->second.ended = true;
  } else {
    sessions_.erase(it);
  }
  return Status::Ok();
}

Result<SessionLease> SessionStore::Acquire(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  EvictIdleLocked(options_.now());
  auto it = sessions_.find(id);
  if (it == sessions_.end() || it->second.ended) {
    return NotFoundError("session '" + id + "' is unknown (never started, ended, or evicted after " +
                         std::to_string(options_.idle_timeout.count()) + " ms idle)");
  }
  if (it->second.in_use) {
    return Status(StatusCode::kAborted, "session '" + id + "' already has a request in flight");
  }
  it->second.in_use = true;
  return SessionLease(this, id, it->second.last_chunk);
}

std::optional<SessionModel> SessionStore::PinnedModel(const std::string& id) const {
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = sessions_.find(id);
  if (it == sessions_.end() || it->second.ended || !it->second.last_chunk) return std::nullopt;
  return SessionModel{it->second.last_chunk->model_name, it->second.last_chunk->model_version};
}

void SessionStore::Release(const std::string& id, std::optional<SessionChunk> committed) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = sessions_.find(id);
  if (it == sessions_.end()) return;
  if (it->second.ended) {
    sessions_.erase(it);
    return;
  }
  it->second.in_use = false;
  it->second.last_used = options_.now();
  if (committed) it->second.last_chunk = std::move(committed);
}

size_t SessionStore::EvictIdle() {
  std::lock_guard<std::mutex> lock(mu_);
  return EvictIdleLocked(options_.now());
}

size_t SessionStore::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return sessions_.size();
}

}  // namespace seam
