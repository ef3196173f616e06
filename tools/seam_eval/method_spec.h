// Method specs for seam-eval: which cross-chunk method an evaluation row runs, with which
// parameters, and the paper's ablation grids.
//
// Contract
// - Grammar of --methods (whitespace around tokens is ignored):
//     LIST   := SPEC ("," SPEC)*
//     SPEC   := NAME [":" PARAM ("," PARAM)*]
//     PARAM  := KEY "=" VALUE
//   A comma-separated token with "=" and no ":" before it continues the current spec's
//   parameters; any other token starts a new spec. So
//     baseline,seam:lambda=0.05,dims=position,window=20,rtc:beta=5,schedule=exp
//   is three specs. Names and their parameters:
//     baseline                 the plain policy (no parameters)
//     seam                     lambda in [0, 0.5], window (M) >= 1,
//                              dims = all | a metadata dim group | indices joined by "+"
//                              (dims=0+1; "+" because "," separates parameters);
//                              SEAM's schedules: start (first guided row >= 0),
//                              profile = flat | linear | cosine | exp, taper (rows > 0),
//                              schedule = linear | quadratic | late, late (steps >= 1),
//                              gate (>= 0, normalized action units)
//     seam-paper               SEAM whose unset parameters are the paper's setting
//                              (GUIDANCE_METHOD_SEAM_PAPER), not the server's defaults;
//                              takes seam's parameters
//     rtc, rtc-nojac           beta > 0, schedule = exp | linear | ones | zeros
//     bid                      n (candidates) in [1, 64], schedule as RTC's
//     act-te                   k (ensemble decay) >= 0; client-side ACT temporal
//                              ensembling over baseline queries
//   Parameters left out take the server's defaults (ModelMetadata.guidance_methods); act-te's
//   k defaults to 0.01.
// - Each spec's key is its text as written (trimmed), e.g. "seam:lambda=0.05,dims=position";
//   it names the row in the JSON and in the tables. Keys must be unique.
// - Errors are INVALID_ARGUMENT naming the offending token and the whole list.
// - Model versions (--model-versions 12,13): the whole plan runs once per version with the
//   same seeds, each row pinned to its version and keyed "<key>@v<N>" (VersionedKey).
//   '@' never appears in a key the grammar accepts (a name with it is unknown), so a
//   versioned key cannot collide with a written one.
// - Ablations (--ablations lambda-dims,window): the seed paper's grids, SEAM only,
//     lambda-dims: lambda in {0.05, 0.10, 0.15, 0.20} x dims in {all, position}, window 20
//     window:      window in {2, 4, ..., 20}, lambda 0.1, dims all
//   at the paper's setting otherwise (seam-paper rows), with canonical keys
//   "seam:lambda=0.05,dims=all,window=20". BuildEvalPlan merges them with
//   the requested specs: a grid point whose effective parameters (after the server's
//   defaults) equal an existing row reuses that row, which then carries both groups.
// Thread-safety: pure functions on values.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "seam/v1/policy.pb.h"
#include "common/status.h"

namespace seam::eval {

enum class MethodKind { kBaseline, kSeam, kRtc, kRtcNoJacobian, kBid, kActTe };

// "baseline", "seam", "rtc", "rtc-nojac", "bid", "act-te".
std::string_view MethodKindName(MethodKind kind);
// The name the server lists in ModelMetadata.guidance_methods for this kind's queries
// ("baseline" for act-te, which sends plain queries).
std::string_view ServerMethodName(MethodKind kind);
seam::v1::GuidanceMethod ServerGuidanceMethod(MethodKind kind);

struct MethodSpec {
  std::string key;
  MethodKind kind = MethodKind::kBaseline;
  // Explicit parameters; unset = the server's default (act-te: kDefaultEnsembleK).
  std::optional<double> lambda;
  std::optional<int> window;
  std::string dims;  // as the server spells it ("position", "0,1"); empty = default
  std::optional<double> beta;
  std::string schedule;
  std::optional<int> num_candidates;
  std::optional<double> ensemble_k;
  // SEAM's schedules; `schedule` above is SEAM's time schedule for SEAM specs.
  bool paper = false;  // "seam-paper": unset fields take the paper's setting
  std::optional<int> window_start;
  std::string profile;
  std::optional<double> taper;
  std::optional<int> late_steps;
  std::optional<double> gate;
};

inline constexpr double kDefaultEnsembleK = 0.01;

Result<MethodSpec> ParseMethodSpec(std::string_view text);
Result<std::vector<MethodSpec>> ParseMethodList(std::string_view text);

// What the server gets in InferRequest.guidance for this spec.
seam::v1::GuidanceParams ToGuidanceParams(const MethodSpec& spec);

enum class Ablation { kLambdaDims, kWindow };
// "lambda-dims", "window": the group names used in the JSON.
std::string_view AblationName(Ablation ablation);
Result<std::vector<Ablation>> ParseAblationList(std::string_view text);
std::vector<MethodSpec> AblationSpecs(Ablation ablation);

// The parameters a spec runs with once the server's defaults fill what it leaves out.
struct EffectiveParams {
  MethodKind kind = MethodKind::kBaseline;
  double lambda = 0.0;
  int window = 0;
  std::string dims;
  double beta = 0.0;
  std::string schedule;
  int num_candidates = 0;
  double ensemble_k = 0.0;
  int window_start = 0;  // SEAM's schedules, as resolved
  std::string profile;
  double taper = 0.0;
  int late_steps = 0;
  double gate = 0.0;
  bool operator==(const EffectiveParams& other) const;
};

// FAILED_PRECONDITION when the server does not offer the spec's method (naming the key and
// what the server lists), or INVALID_ARGUMENT for a dim group the model lacks or a window
// above the horizon.
Result<EffectiveParams> ResolveParams(const MethodSpec& spec, const seam::v1::ModelMetadata& metadata);

// One evaluated row: the spec, what it resolved to, how many episodes per task it runs and
// which report groups it belongs to ("main", "lambda-dims", "window").
struct PlannedMethod {
  MethodSpec spec;
  EffectiveParams params;
  int episodes_per_task = 0;
  std::vector<std::string> groups;
  // The model version the row's requests name (--model-versions); 0 = the run's model
  // selector (--model-version, --version-label, or the server's default).
  int64_t model_version = 0;
};

struct EvalPlan {
  std::vector<PlannedMethod> methods;
  // --model-versions: each version's metadata, for the rows pinned to it.
  std::map<int64_t, seam::v1::ModelMetadata> version_metadata;
};

// The metadata a row runs against: its version's, or `run_metadata` for unpinned rows.
const seam::v1::ModelMetadata& MetadataFor(const EvalPlan& plan, const PlannedMethod& method,
                                           const seam::v1::ModelMetadata& run_metadata);

// "12,13": positive integers (digits only), each once; INVALID_ARGUMENT naming
// --model-versions and the bad token otherwise.
Result<std::vector<int64_t>> ParseModelVersions(std::string_view text);

// "seam:lambda=0.05" at version 12: "seam:lambda=0.05@v12".
std::string VersionedKey(std::string_view key, int64_t version);

// Requested specs first (group "main", `episodes_per_task` each), then each ablation's grid
// (`ablation_episodes_per_task`, plus a baseline row for the grid's "none" line), merged as
// described above. Errors: any spec the server cannot run (ResolveParams).
Result<EvalPlan> BuildEvalPlan(const std::vector<MethodSpec>& requested, const std::vector<Ablation>& ablations,
                               int episodes_per_task, int ablation_episodes_per_task,
                               const seam::v1::ModelMetadata& metadata);

// BuildEvalPlan once per version against that version's metadata, version after version in
// the order given: every row keyed VersionedKey and pinned to its version, and the
// metadata kept in version_metadata. Errors name the version.
Result<EvalPlan> BuildVersionedPlan(const std::vector<MethodSpec>& requested, const std::vector<Ablation>& ablations,
                                    int episodes_per_task, int ablation_episodes_per_task,
                                    const std::vector<std::pair<int64_t, seam::v1::ModelMetadata>>& versions);

}  // namespace seam::eval
