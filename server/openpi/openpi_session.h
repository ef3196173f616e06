// What an openpi connection knows about SEAM, for a client that knows nothing of it:
// the per-connection options from the URI, the episode boundary rules, and the
// seam.v1.InferRequest each observation becomes (docs/openpi.md, "SEAM over openpi").
//
// Contract
// - ParseOpenpiQuery(target): the upgrade request's target, "/path?method=seam&execute=5".
//   Keys: method (baseline, seam, seam-paper, rtc, rtc-nojac, bid), execute (K, >= 0),
//   lambda (SEAM λ in [0, 0.5]), window (M >= 1), dims (as GuidanceParams.dims), SEAM's
//   schedules profile (flat, linear, cosine, exp), taper (rows > 0), start (first guided
//   row >= 0), schedule (linear, quadratic, late), late_steps (>= 1) and gate (>= 0),
//   steps (Euler steps >= 1), gap_ms (the episode gap, >= 0). Values are percent-decoded. An unknown key, a
//   repeated key or a value that does not parse is INVALID_ARGUMENT naming the key. The
//   path is ignored: openpi clients connect to "/".
// - OpenpiEpisode::Next decides, per request, whether it starts a new episode: the first
//   request of the connection, `seam/reset`, a prompt other than the last request's, or
//   more than the episode gap since the last result was sent. A new episode has no tail.
// - BuildOpenpiInferRequest: the observation, the method (the request's `seam/method`, else
//   the connection's, else the server default: GUIDANCE_METHOD_UNSPECIFIED), λ, M, dims and
//   steps from the connection, the seed from `seam/seed`, and, unless the episode is new
//   or no chunk was sent yet, SessionProgress{session_id, the last chunk, executed} with
//   executed = `seam/executed`, else the connection's K. An unknown `seam/method` is
//   INVALID_ARGUMENT naming the key.
// Thread-safety: values and functions; an OpenpiEpisode belongs to one connection.
#pragma once

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "common/status.h"
#include "seam/v1/policy.pb.h"
#include "server/openpi/openpi_observation.h"

namespace seam {

// Server-wide defaults (seam-server flags).
struct OpenpiSessionDefaults {
  int execute_steps = 0;  // --openpi-execute-steps: actions run per call; 0 = the bundle's K
  // --openpi-episode-gap-ms: a longer pause between a result and the next request starts a
  // new episode. openpi's LIBERO client resets its simulator between episodes without a
  // word to the server; at 5 actions per call and 10-20 Hz, calls come every 0.25-0.5 s.
  std::chrono::milliseconds episode_gap{2000};
};

// Per-connection overrides from the URI's query string; unset = the defaults.
struct OpenpiConnectionOptions {
  std::optional<std::string> method;
  std::optional<int> execute;
  std::optional<double> lambda;
  std::optional<int> window;
  std::optional<std::string> dims;
  std::optional<std::string> profile;  // SEAM row profile
  std::optional<double> taper;
  std::optional<int> window_start;      // "start"
  std::optional<std::string> schedule;  // SEAM time schedule
  std::optional<int> late_steps;
  std::optional<double> gate;
  std::optional<int> steps;
  std::optional<std::chrono::milliseconds> gap;
};

Result<OpenpiConnectionOptions> ParseOpenpiQuery(std::string_view target);

// The guidance method a name selects ("seam", "baseline", ...); INVALID_ARGUMENT naming
// `key` and the known names otherwise.
Result<seam::v1::GuidanceMethod> OpenpiMethodFromName(std::string_view name, std::string_view key);

enum class OpenpiBoundary { kContinue, kFirst, kReset, kPromptChanged, kIdleGap };
const char* OpenpiBoundaryName(OpenpiBoundary boundary);

class OpenpiEpisode {
 public:
  using Clock = std::chrono::steady_clock;
  explicit OpenpiEpisode(std::chrono::milliseconds gap) : gap_(gap) {}

  // Called once per request, before it is sent on; remembers the prompt.
  OpenpiBoundary Next(std::string_view prompt, bool reset, Clock::time_point now);
  // The result of the last request was sent at `now`, as chunk `chunk_id`.
  void ChunkSent(uint64_t chunk_id, Clock::time_point now);
  uint64_t last_chunk_id() const { return last_chunk_id_; }

 private:
  std::chrono::milliseconds gap_;
  bool started_ = false;
  std::string prompt_;
  uint64_t last_chunk_id_ = 0;  // 0: none sent in this episode
  std::optional<Clock::time_point> last_sent_;
};

// What one connection runs with: the defaults merged with its URI options.
struct OpenpiConnectionSettings {
  std::optional<seam::v1::GuidanceMethod> method;  // unset: the server's default
  int execute_steps = 0;                           // K, resolved against the bundle
  std::optional<double> lambda;
  std::optional<int> window;
  std::string dims;
  std::string profile;  // SEAM's schedules; empty / unset = the server's defaults
  std::optional<double> taper;
  std::optional<int> window_start;
  std::string schedule;
  std::optional<int> late_steps;
  std::optional<double> gate;
  std::optional<int> steps;
  std::chrono::milliseconds gap{0};
};

// Merges; `bundle_execute_steps` is the manifest's K, `horizon` its H (K must be <= H).
Result<OpenpiConnectionSettings> ResolveOpenpiSettings(const OpenpiSessionDefaults& defaults,
                                                       const OpenpiConnectionOptions& uri, int bundle_execute_steps,
                                                       int horizon);

// `session_id`: the connection's server session; `last_chunk_id`: 0 when this request
// starts an episode (or none was sent), else the chunk it continues.
Result<seam::v1::InferRequest> BuildOpenpiInferRequest(OpenpiDecoded decoded, const OpenpiConnectionSettings& settings,
                                                       const std::string& session_id, uint64_t last_chunk_id,
                                                       int horizon, const std::string& request_id);

}  // namespace seam
