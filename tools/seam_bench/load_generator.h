// The load generator of `seam-bench load`: virtual robots that run a realistic chunk loop
// against seam-server, over gRPC (PolicyClient) or openpi's WebSocket protocol
// (OpenpiTransport), swept over concurrency levels like perf_analyzer's --concurrency-range.
//
// Contract
// - A level of concurrency C runs C virtual robots, each on its own thread, each with one
//   blocking Infer in flight at a time. A robot's request is what a robot sends: one uint8
//   RGB image of image_size × image_size (0 = the metadata's image_size) per camera the
//   metadata lists (up to 3), a few pixels changed on every request so nothing upstream can
//   cache it; the state (metadata state_dim floats, drifting a little per request); the
//   prompt ("" = the model's first example prompt, DefaultPrompt); a seed from the robot's
//   RNG; and, over gRPC, the previous chunk:
//     tail mode:    previous_tail = rows [K, H) of the robot's last chunk (robot units), none
//                   before the first reply or when K = H. Stateless: any replica can answer.
//     session mode: the robot calls StartSession once per level and sends
//                   session {session_id, chunk_id, executed_actions = K} (chunk_id 0 and
//                   executed_actions 0 before its first reply); EndSession at the level's
//                   end. A NOT_FOUND reply (session evicted, or another replica answered)
//                   or FAILED_PRECONDITION (stale chunk id: a reply the client gave up on
//                   moved the session on) starts a new session; while none can be started,
//                   the robot's requests count as failed with StartSession's code. Needs
//                   one server or affinity between replicas.
//   K = execute_steps (0 = the metadata's default_execute_steps), in [1, H].
//   After a failed request the robot resends with the same previous chunk.
// - protocol openpi: each robot opens its own connection to openpi_target per level,
//   ws://HOST:PORT/?execute=K (with openpi_api_key as its Api-Key when set), and sends the
//   same request as openpi's observation map (openpi_transport.h) with no previous chunk:
//   the connection is the server's session, which joins each request to the chunk it sent
//   last (so the first request of a connection is not joined; the warm-up covers it). A
//   failed request closes the connection (openpi's errors end it); the robot's next request
//   connects again, and while it cannot, its requests count as failed with the connect's
//   code. A robot that cannot connect at the level's start fails the run. `mode` does not
//   apply (session is refused). The metadata still comes from gRPC's GetMetadata, and a
//   sample's server timing is the total (openpi's infer_ms: frame received to result
//   ready) and the model batch (model_batch). With openpi_batch = N > 1 each robot's
//   connection sends batched frames of N rows (copies of its request, each its own seed;
//   one method draw per frame): every row is a sample with the frame's latency, and
//   requests_per_level counts rows.
// - Control rate: with control_hz > 0, a robot sends its next request K / control_hz
//   seconds after the previous reply (it executes K actions meanwhile); 0 = as fast as
//   possible (closed loop, back to back). Over openpi the connection asks for an episode
//   gap (gap_ms) of twice that period, at least 2 s, so pacing never reads as a new episode.
// - A/B traffic: each request's method is drawn from the mix with the robot's own RNG,
//   std::mt19937_64 seeded from (seed, level index, robot index), so a run is reproducible
//   in which methods are asked for (not in timing). The method's parameters are the
//   server's defaults.
// - Model versions (docs/model-repository.md; gRPC only): every request carries
//   options.model (--model-name, --model-version); with a version_mix, each request names
//   a version drawn with those weights from a second RNG of the robot's
//   (VersionDrawSeed), so the versions asked for are reproducible from the seed and the
//   method and noise draws are the same as without a mix. Each sample records the version
//   it named and the one that answered (InferResponse.model_version). A version mix needs
//   tail mode: a session's chunks belong to one version.
// - Per level: every robot first sends `warmup` requests (not measured); when all robots
//   are done warming up, the measured window opens. It ends after `duration_s` (no request
//   starts later; the ones in flight finish and count) or, with requests_per_level > 0,
//   after that many measured requests over all robots together. wall_s runs from the
//   window's opening to the last robot's stop (its last reply, or the end of the duration
//   for a robot waiting out its control period).
// - Errors: RunLevel / RunLoad return INVALID_ARGUMENT for options that cannot run on the
//   model (ValidateLoadOptions), and a robot's failed StartSession or openpi connect as its
//   error. Failed requests are never errors of the run: they are counted by status code,
//   and LevelStats::first_errors keeps the first message of each code (warm-up included).
// Thread-safety: ParseMix and friends are pure. RunLevel / RunLoad block the calling thread
// until the level(s) end; they use `client` from several threads (PolicyClient is
// thread-safe; each openpi connection belongs to its robot's thread) and call `progress` on
// the calling thread only.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "client/client_lib/model_selector.h"
#include "client/client_lib/policy_client.h"
#include "common/status.h"
#include "seam/v1/policy.pb.h"
#include "tools/seam_bench/load_report.h"

namespace seam::load {

enum class LoadMethod { kBaseline, kSeam, kSeamPaper, kRtc, kRtcNoJacobian, kBid };

// "baseline", "seam", "seam-paper", "rtc", "rtc-nojac", "bid", as ModelMetadata.guidance_methods
// names them.
std::string_view LoadMethodName(LoadMethod method);
seam::v1::GuidanceMethod ToGuidanceMethod(LoadMethod method);

struct MixEntry {
  LoadMethod method = LoadMethod::kSeam;
  double fraction = 1.0;
};

// "seam=0.5,baseline=0.5": NAME=FRACTION pairs (whitespace ignored); a lone NAME means
// NAME=1. Names are the five above, each at most once; fractions are finite, in [0, 1],
// and sum to 1 within 1e-6. Entries with fraction 0 are kept (reported with no requests).
// INVALID_ARGUMENT naming the token and the whole mix otherwise.
Result<std::vector<MixEntry>> ParseMix(std::string_view text);
// "seam=0.5,baseline=0.5".
std::string MixString(const std::vector<MixEntry>& mix);
// The entry for u in [0, 1): the first whose cumulative fraction exceeds u (rounding at the
// top goes to the last entry with a positive fraction).
LoadMethod DrawMethod(const std::vector<MixEntry>& mix, double u);

// A --version-mix entry: requests name `version` with probability weight / Σ weights.
struct VersionWeight {
  int64_t version = 0;
  double weight = 1.0;
};

// "12=0.9,13=0.1": VERSION=WEIGHT pairs (whitespace ignored); a lone VERSION means
// VERSION=1. Versions are positive integers without a sign, each at most once; weights are
// finite and > 0 and need not sum to 1 (they are normalized). INVALID_ARGUMENT naming
// --version-mix, the bad token and the whole mix otherwise.
Result<std::vector<VersionWeight>> ParseVersionMix(std::string_view text);
// "12=0.9,13=0.1".
std::string VersionMixString(const std::vector<VersionWeight>& mix);
// The version for u in [0, 1): the first whose cumulative normalized weight exceeds u
// (rounding at the top goes to the last entry); 0 for an empty mix.
int64_t DrawVersion(const std::vector<VersionWeight>& mix, double u);

// Version draws from one seed: std::mt19937_64 and 53 random bits per draw, both fixed by
// the standard, so a seed gives the same sequence with every standard library.
class VersionSampler {
 public:
  VersionSampler(std::vector<VersionWeight> mix, uint64_t seed);
  int64_t Next();  // 0 for an empty mix (and then no random number is used)

 private:
  std::vector<VersionWeight> mix_;
  std::mt19937_64 rng_;
};

// The seed of the version draws of robot `robot` at level `level` of a load seeded `seed`:
// a stream of its own, apart from the robot's method and noise draws.
uint64_t VersionDrawSeed(uint64_t seed, int level, int robot);

// "1,2,4,8": positive integers up to kMaxConcurrency, in the order given.
inline constexpr int kMaxConcurrency = 4096;
Result<std::vector<int>> ParseConcurrencyList(std::string_view text);

enum class ChainMode { kSession, kTail };
std::string_view ChainModeName(ChainMode mode);  // "session", "tail"
Result<ChainMode> ParseChainMode(std::string_view text);

// How robots reach the server: seam.v1 gRPC, or openpi's WebSocket protocol.
enum class LoadProtocol { kGrpc, kOpenpi };
std::string_view LoadProtocolName(LoadProtocol protocol);  // "grpc", "openpi"
Result<LoadProtocol> ParseLoadProtocol(std::string_view text);

struct LoadOptions {
  std::vector<int> concurrency = {1};
  double duration_s = 10.0;        // per level, when requests_per_level == 0
  int64_t requests_per_level = 0;  // measured requests per level, all robots together
  int warmup = 2;                  // per robot and level
  double control_hz = 0.0;         // 0 = as fast as possible
  int execute_steps = 0;           // K; 0 = the metadata's default_execute_steps
  std::vector<MixEntry> mix = {{LoadMethod::kSeam, 1.0}};
  ChainMode mode = ChainMode::kTail;
  std::chrono::milliseconds deadline{30000};
  uint64_t seed = 0;
  int image_size = 0;  // pixels per side; 0 = the metadata's image_size
  std::string prompt;  // "" = DefaultPrompt(metadata): its first example prompt
  LoadProtocol protocol = LoadProtocol::kGrpc;
  std::string openpi_target;   // HOST:PORT of seam-server's --openpi-listen; openpi only
  std::string openpi_api_key;  // sent as "Authorization: Api-Key <key>"; "" = none
  int openpi_batch = 1;        // rows per openpi frame; > 1 sends {"batch": [...]} frames
  // Which model answers (gRPC only): sent with every request; with a version_mix, its
  // model_version is replaced by each request's draw (and must be 0).
  ModelSelector model;
  std::vector<VersionWeight> version_mix;  // empty: every request names model.model_version
};

// INVALID_ARGUMENT for options out of range (no levels, non-positive duration, negative
// warm-up or rate, an effective image size outside [1, 4096], K outside [1, H], an empty mix; over
// openpi, an openpi_target that is not HOST:PORT, session mode, or a model or version
// named; an invalid model selector, a version mix with a model version or label too, a
// version or weight out of range in it, or with session mode) and
// FAILED_PRECONDITION for a mix method the server does not list in guidance_methods
// (unchecked when the server lists none).
Status ValidateLoadOptions(const LoadOptions& options, const seam::v1::ModelMetadata& metadata);
// The model and version-mix part of ValidateLoadOptions, which needs no metadata: checked
// before the first call, so a refused combination never waits on a server.
Status ValidateModelOptions(const LoadOptions& options);

// A version mix sends requests built from one version's metadata to every version in it:
// FAILED_PRECONDITION naming both versions and the field when `other` differs from `first`
// in horizon, real_action_dim, state_dim or cameras.
Status CheckSameRequestShape(const seam::v1::ModelMetadata& first, int64_t first_version,
                             const seam::v1::ModelMetadata& other, int64_t other_version);

// K after the default: options.execute_steps, or the metadata's.
int EffectiveExecuteSteps(const LoadOptions& options, const seam::v1::ModelMetadata& metadata);
// The image side after the default: options.image_size, or the metadata's.
int EffectiveImageSize(const LoadOptions& options, const seam::v1::ModelMetadata& metadata);
// The prompt after the default: options.prompt, or DefaultPrompt(metadata).
std::string EffectivePrompt(const LoadOptions& options, const seam::v1::ModelMetadata& metadata);

// The settings block of the JSON report: every option, with K resolved; "protocol", and
// "openpi_target" (null over gRPC). Over openpi "mode" is "connection". "model_name",
// "model_version" (0 = none named) and "version_mix" ({"12": 0.9, ...}, null without one).
nlohmann::ordered_json SettingsJson(const LoadOptions& options, const seam::v1::ModelMetadata& metadata,
                                    const std::vector<std::string>& targets);
// The model block: name, config, version (the weights' hash), repository_version
// (ModelMetadata.version), horizon, dims, cameras, server version.
nlohmann::ordered_json ModelJson(const seam::v1::ModelMetadata& metadata);

// A snapshot for a progress line, taken on the calling thread every progress interval.
struct LevelProgress {
  int level_index = 0;
  int concurrency = 0;
  bool warming_up = true;
  int64_t warmup_done = 0;    // warm-up requests answered, all robots
  int64_t measured_done = 0;  // measured requests answered, all robots
  int64_t ok = 0;
  int64_t errors = 0;
  double measured_s = 0;  // time since the measured window opened
};
using ProgressFn = std::function<void(const LevelProgress&)>;

struct RunHooks {
  ProgressFn progress;  // may be empty
  std::chrono::milliseconds progress_interval{250};
};

Result<LevelStats> RunLevel(PolicyClient& client, const seam::v1::ModelMetadata& metadata, const LoadOptions& options,
                            int level_index, const RunHooks& hooks = {});

// Every level of options.concurrency in order; stops at the first level that fails.
Result<std::vector<LevelStats>> RunLoad(PolicyClient& client, const seam::v1::ModelMetadata& metadata,
                                        const LoadOptions& options, const RunHooks& hooks = {});

}  // namespace seam::load
