#include "tools/seam_eval/method_spec.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <utility>

#include "common/strings.h"
#include "proto/guidance_methods.h"

namespace seam::eval {
namespace {

// seam-eval's kinds; "seam-paper" parses as kSeam with `paper` set.
constexpr MethodKind kAllKinds[] = {MethodKind::kBaseline,      MethodKind::kSeam, MethodKind::kRtc,
                                    MethodKind::kRtcNoJacobian, MethodKind::kBid,  MethodKind::kActTe};

// "seam-paper", the name of SEAM at the paper's setting in the method table.
std::string_view SeamPaperName() { return GuidanceMethodNameOr(seam::v1::GUIDANCE_METHOD_SEAM_PAPER, "seam-paper"); }

Status SpecError(std::string_view token, std::string_view spec, const std::string& why) {
  return InvalidArgumentError("method spec '" + std::string(spec) + "': '" + std::string(token) + "': " + why);
}

Result<double> ParseDouble(std::string_view value, std::string_view token, std::string_view spec) {
  const std::string text(value);
  char* end = nullptr;
  errno = 0;
  const double parsed = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size() || errno != 0 || !std::isfinite(parsed)) {
    return SpecError(token, spec, "'" + text + "' is not a number");
  }
  return parsed;
}

Result<int> ParseInt(std::string_view value, std::string_view token, std::string_view spec) {
  const std::string text(value);
  char* end = nullptr;
  errno = 0;
  const long parsed = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || end != text.c_str() + text.size() || errno != 0 || parsed < -1000000 || parsed > 1000000) {
    return SpecError(token, spec, "'" + text + "' is not an integer");
  }
  return static_cast<int>(parsed);
}

bool IsSeamSchedule(std::string_view value) { return value == "linear" || value == "quadratic" || value == "late"; }

bool IsSeamProfile(std::string_view value) {
  return value == "flat" || value == "linear" || value == "cosine" || value == "exp";
}

bool IsSchedule(std::string_view value) {
  return value == "exp" || value == "linear" || value == "ones" || value == "zeros";
}

bool IsIndexList(std::string_view dims) {
  if (dims.empty()) return false;
  for (char c : dims) {
    if ((c < '0' || c > '9') && c != ',') return false;
  }
  return true;
}

// Applies one KEY=VALUE to `spec`, checking that the method takes it and that it is in range.
Status ApplyParam(std::string_view token, std::string_view spec_text, MethodSpec& spec) {
  const size_t eq = token.find('=');
  const std::string_view key = Trim(token.substr(0, eq));
  const std::string_view value = Trim(token.substr(eq + 1));
  const MethodKind kind = spec.kind;
  const auto unknown = [&]() {
    std::string takes;
    switch (kind) {
      case MethodKind::kBaseline: takes = "takes no parameters"; break;
      case MethodKind::kSeam: takes = "takes lambda, window, dims, start, profile, taper, schedule, late, gate"; break;
      case MethodKind::kRtc:
      case MethodKind::kRtcNoJacobian: takes = "takes beta, schedule"; break;
      case MethodKind::kBid: takes = "takes n, schedule"; break;
      case MethodKind::kActTe: takes = "takes k"; break;
    }
    return SpecError(token, spec_text, std::string(MethodKindName(kind)) + " " + takes);
  };
  if (kind == MethodKind::kSeam && key == "lambda") {
    SEAM_ASSIGN_OR_RETURN(const double lambda, ParseDouble(value, token, spec_text));
    if (lambda < 0.0 || lambda > 0.5) return SpecError(token, spec_text, "lambda must be in [0, 0.5]");
    spec.lambda = lambda;
  } else if (kind == MethodKind::kSeam && key == "window") {
    SEAM_ASSIGN_OR_RETURN(const int window, ParseInt(value, token, spec_text));
    if (window < 1) return SpecError(token, spec_text, "window must be >= 1");
    spec.window = window;
  } else if (kind == MethodKind::kSeam && key == "dims") {
    std::string dims(value);
    if (dims.empty()) return SpecError(token, spec_text, "dims is empty");
    if (dims.find_first_not_of("0123456789+") == std::string::npos) {
      for (char& c : dims) {
        if (c == '+') c = ',';
      }
      if (dims.front() == ',' || dims.back() == ',' || dims.find(",,") != std::string::npos) {
        return SpecError(token, spec_text, "dim indices are joined by single '+' (dims=0+1)");
      }
    } else if (dims.find_first_of("+,") != std::string::npos) {
      return SpecError(token, spec_text, "dims is 'all', a dim group name, or indices joined by '+'");
    }
    spec.dims = std::move(dims);
  } else if (kind == MethodKind::kSeam && key == "start") {
    SEAM_ASSIGN_OR_RETURN(const int start, ParseInt(value, token, spec_text));
    if (start < 0) return SpecError(token, spec_text, "start must be >= 0");
    spec.window_start = start;
  } else if (kind == MethodKind::kSeam && key == "profile") {
    if (!IsSeamProfile(value)) return SpecError(token, spec_text, "profile must be flat, linear, cosine or exp");
    spec.profile = std::string(value);
  } else if (kind == MethodKind::kSeam && key == "taper") {
    SEAM_ASSIGN_OR_RETURN(const double taper, ParseDouble(value, token, spec_text));
    if (taper <= 0.0) return SpecError(token, spec_text, "taper must be > 0 rows");
    spec.taper = taper;
  } else if (kind == MethodKind::kSeam && key == "schedule") {
    if (!IsSeamSchedule(value)) return SpecError(token, spec_text, "SEAM's schedule must be linear, quadratic or late");
    spec.schedule = std::string(value);
  } else if (kind == MethodKind::kSeam && key == "late") {
    SEAM_ASSIGN_OR_RETURN(const int late, ParseInt(value, token, spec_text));
    if (late < 1) return SpecError(token, spec_text, "late must be >= 1 steps");
    spec.late_steps = late;
  } else if (kind == MethodKind::kSeam && key == "gate") {
    SEAM_ASSIGN_OR_RETURN(const double gate, ParseDouble(value, token, spec_text));
    if (gate < 0.0) return SpecError(token, spec_text, "gate must be >= 0");
    spec.gate = gate;
  } else if ((kind == MethodKind::kRtc || kind == MethodKind::kRtcNoJacobian) && key == "beta") {
    SEAM_ASSIGN_OR_RETURN(const double beta, ParseDouble(value, token, spec_text));
    if (beta <= 0.0) return SpecError(token, spec_text, "beta must be > 0");
    spec.beta = beta;
  } else if ((kind == MethodKind::kRtc || kind == MethodKind::kRtcNoJacobian || kind == MethodKind::kBid) &&
             key == "schedule") {
    if (!IsSchedule(value)) {
      return SpecError(token, spec_text, "schedule must be exp, linear, ones or zeros");
    }
    spec.schedule = std::string(value);
  } else if (kind == MethodKind::kBid && key == "n") {
    SEAM_ASSIGN_OR_RETURN(const int n, ParseInt(value, token, spec_text));
    if (n < 1 || n > 64) return SpecError(token, spec_text, "n must be in [1, 64]");
    spec.num_candidates = n;
  } else if (kind == MethodKind::kActTe && key == "k") {
    SEAM_ASSIGN_OR_RETURN(const double k, ParseDouble(value, token, spec_text));
    if (k < 0.0) return SpecError(token, spec_text, "k must be >= 0");
    spec.ensemble_k = k;
  } else {
    return unknown();
  }
  return Status::Ok();
}

// Splits on commas, keeping the position-free tokens trimmed.
std::vector<std::string_view> SplitTokens(std::string_view text) {
  std::vector<std::string_view> tokens;
  size_t start = 0;
  while (true) {
    const size_t comma = text.find(',', start);
    tokens.push_back(Trim(text.substr(start, comma == std::string_view::npos ? comma : comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return tokens;
}

// True for a token that continues the current spec: KEY=VALUE with no ':' before the '='.
bool IsParamToken(std::string_view token) {
  const size_t eq = token.find('=');
  if (eq == std::string_view::npos) return false;
  const size_t colon = token.find(':');
  return colon == std::string_view::npos || colon > eq;
}

std::string FormatNumber(double value) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g", value);
  return text;
}

const seam::v1::GuidanceDefaults* FindDefaults(const seam::v1::ModelMetadata& metadata, std::string_view name) {
  for (const auto& defaults : metadata.guidance_methods()) {
    if (defaults.name() == name) return &defaults;
  }
  return nullptr;
}

}  // namespace

std::string_view MethodKindName(MethodKind kind) {
  if (kind == MethodKind::kActTe) {
    const GuidanceMethodInfo* act_te = FindGuidanceMethod("act-te");
    return act_te != nullptr ? act_te->name : "act-te";
  }
  return GuidanceMethodNameOr(ServerGuidanceMethod(kind), "?");
}

std::string_view ServerMethodName(MethodKind kind) {
  return kind == MethodKind::kActTe ? MethodKindName(MethodKind::kBaseline) : MethodKindName(kind);
}

seam::v1::GuidanceMethod ServerGuidanceMethod(MethodKind kind) {
  switch (kind) {
    case MethodKind::kBaseline:
    case MethodKind::kActTe: return seam::v1::GUIDANCE_METHOD_NONE;
    case MethodKind::kSeam: return seam::v1::GUIDANCE_METHOD_SEAM;
    case MethodKind::kRtc: return seam::v1::GUIDANCE_METHOD_RTC;
    case MethodKind::kRtcNoJacobian: return seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN;
    case MethodKind::kBid: return seam::v1::GUIDANCE_METHOD_BID;
  }
  return seam::v1::GUIDANCE_METHOD_UNSPECIFIED;
}

Result<MethodSpec> ParseMethodSpec(std::string_view text) {
  const std::string_view spec_text = Trim(text);
  const size_t colon = spec_text.find(':');
  const std::string_view name = Trim(spec_text.substr(0, colon));
  MethodSpec spec;
  spec.key = std::string(spec_text);
  bool known = false;
  for (MethodKind kind : kAllKinds) {
    if (name == MethodKindName(kind)) {
      spec.kind = kind;
      known = true;
    }
  }
  if (name == SeamPaperName()) {
    spec.kind = MethodKind::kSeam;
    spec.paper = true;
    known = true;
  }
  if (!known) {
    return InvalidArgumentError("method spec '" + std::string(spec_text) + "': unknown method '" + std::string(name) +
                                "'; known: " + JoinedGuidanceMethodNames(", ", /*with_client_side=*/true));
  }
  if (colon == std::string_view::npos) return spec;
  const std::string_view params = spec_text.substr(colon + 1);
  if (Trim(params).empty()) {
    return SpecError(spec_text, spec_text, "':' must be followed by KEY=VALUE parameters");
  }
  std::vector<std::string> seen;
  for (std::string_view token : SplitTokens(params)) {
    if (!IsParamToken(token)) return SpecError(token, spec_text, "expected KEY=VALUE");
    const std::string key(Trim(token.substr(0, token.find('='))));
    for (const std::string& earlier : seen) {
      if (earlier == key) return SpecError(token, spec_text, "'" + key + "' is given twice");
    }
    seen.push_back(key);
    SEAM_RETURN_IF_ERROR(ApplyParam(token, spec_text, spec));
  }
  return spec;
}

Result<std::vector<MethodSpec>> ParseMethodList(std::string_view text) {
  const std::string list(Trim(text));
  if (list.empty()) return InvalidArgumentError("--methods is empty");
  // Regroup the comma-separated tokens into spec texts first, so each spec is parsed whole.
  std::vector<std::string> spec_texts;
  for (std::string_view token : SplitTokens(list)) {
    if (token.empty()) {
      return InvalidArgumentError("--methods '" + list + "': empty entry (two commas in a row?)");
    }
    if (IsParamToken(token)) {
      if (spec_texts.empty()) {
        return InvalidArgumentError("--methods '" + list + "': parameter '" + std::string(token) +
                                    "' comes before any method");
      }
      if (spec_texts.back().find(':') == std::string::npos) {
        return InvalidArgumentError("--methods '" + list + "': parameter '" + std::string(token) + "' follows '" +
                                    spec_texts.back() + "', which has no ':' (write NAME:KEY=VALUE)");
      }
      spec_texts.back() += "," + std::string(token);
    } else {
      spec_texts.emplace_back(token);
    }
  }
  std::vector<MethodSpec> specs;
  for (const std::string& spec_text : spec_texts) {
    Result<MethodSpec> spec = ParseMethodSpec(spec_text);
    if (!spec.ok()) return spec.status().WithContext("--methods '" + list + "'");
    for (const MethodSpec& earlier : specs) {
      if (earlier.key == spec->key) {
        return InvalidArgumentError("--methods '" + list + "': '" + spec->key + "' is listed twice");
      }
    }
    specs.push_back(std::move(spec).value());
  }
  return specs;
}

seam::v1::GuidanceParams ToGuidanceParams(const MethodSpec& spec) {
  seam::v1::GuidanceParams params;
  params.set_method(spec.paper ? seam::v1::GUIDANCE_METHOD_SEAM_PAPER : ServerGuidanceMethod(spec.kind));
  if (spec.window_start) params.set_window_start(*spec.window_start);
  if (!spec.profile.empty()) params.set_row_profile(spec.profile);
  if (spec.taper) params.set_taper(*spec.taper);
  if (spec.late_steps) params.set_late_steps(*spec.late_steps);
  if (spec.gate) params.set_gate(*spec.gate);
  if (spec.lambda) params.set_lambda(*spec.lambda);
  if (spec.window) params.set_window(*spec.window);
  if (!spec.dims.empty()) params.set_dims(spec.dims);
  if (spec.beta) params.set_beta(*spec.beta);
  if (!spec.schedule.empty()) params.set_schedule(spec.schedule);
  if (spec.num_candidates) params.set_num_candidates(*spec.num_candidates);
  return params;
}

std::string_view AblationName(Ablation ablation) {
  return ablation == Ablation::kLambdaDims ? "lambda-dims" : "window";
}

Result<std::vector<Ablation>> ParseAblationList(std::string_view text) {
  std::vector<Ablation> ablations;
  if (Trim(text).empty()) return ablations;
  for (std::string_view token : SplitTokens(text)) {
    Ablation ablation;
    if (token == "lambda-dims") {
      ablation = Ablation::kLambdaDims;
    } else if (token == "window") {
      ablation = Ablation::kWindow;
    } else {
      return InvalidArgumentError("--ablations '" + std::string(text) + "': unknown ablation '" + std::string(token) +
                                  "'; known: lambda-dims, window");
    }
    for (Ablation earlier : ablations) {
      if (earlier == ablation) {
        return InvalidArgumentError("--ablations '" + std::string(text) + "': '" + std::string(token) +
                                    "' is listed twice");
      }
    }
    ablations.push_back(ablation);
  }
  return ablations;
}

std::vector<MethodSpec> AblationSpecs(Ablation ablation) {
  std::vector<MethodSpec> specs;
  const auto add = [&specs](double lambda, const std::string& dims, int window) {
    MethodSpec spec;
    spec.kind = MethodKind::kSeam;
    spec.paper = true;  // the paper's grid: everything it does not vary is the paper's
    spec.lambda = lambda;
    spec.dims = dims;
    spec.window = window;
    spec.key = "seam:lambda=" + FormatNumber(lambda) + ",dims=" + dims + ",window=" + std::to_string(window);
    specs.push_back(std::move(spec));
  };
  if (ablation == Ablation::kLambdaDims) {
    for (const char* dims : {"all", "position"}) {
      for (double lambda : {0.05, 0.10, 0.15, 0.20}) add(lambda, dims, 20);
    }
  } else {
    for (int window = 2; window <= 20; window += 2) add(0.1, "all", window);
  }
  return specs;
}

bool EffectiveParams::operator==(const EffectiveParams& other) const {
  return kind == other.kind && lambda == other.lambda && window == other.window && dims == other.dims &&
         beta == other.beta && schedule == other.schedule && num_candidates == other.num_candidates &&
         ensemble_k == other.ensemble_k && window_start == other.window_start && profile == other.profile &&
         taper == other.taper && late_steps == other.late_steps && gate == other.gate;
}

Result<EffectiveParams> ResolveParams(const MethodSpec& spec, const seam::v1::ModelMetadata& metadata) {
  const std::string_view server_name = spec.paper ? SeamPaperName() : ServerMethodName(spec.kind);
  const seam::v1::GuidanceDefaults* defaults = FindDefaults(metadata, server_name);
  if (defaults == nullptr) {
    std::string offered;
    for (const auto& d : metadata.guidance_methods()) {
      if (!offered.empty()) offered += ", ";
      offered += d.name();
    }
    return FailedPreconditionError(
        "method '" + spec.key + "' needs the server method '" + std::string(server_name) +
        "', which the server does not offer (it lists: " + (offered.empty() ? "none" : offered) + ")");
  }
  EffectiveParams params;
  params.kind = spec.kind;
  switch (spec.kind) {
    case MethodKind::kBaseline: break;
    case MethodKind::kSeam: {
      params.lambda = spec.lambda.value_or(defaults->lambda());
      params.window = spec.window.value_or(defaults->window());
      params.dims = !spec.dims.empty() ? spec.dims : defaults->dims();
      if (params.dims.empty()) params.dims = "all";
      params.window_start = spec.window_start.value_or(defaults->window_start());
      params.profile = !spec.profile.empty() ? spec.profile : defaults->row_profile();
      if (params.profile.empty()) params.profile = "flat";
      params.taper = params.profile == "flat" ? 0.0 : spec.taper.value_or(defaults->taper());
      params.schedule = !spec.schedule.empty() ? spec.schedule : defaults->schedule();
      if (params.schedule.empty()) params.schedule = "linear";
      params.late_steps = params.schedule == "late" ? spec.late_steps.value_or(defaults->late_steps()) : 0;
      params.gate = spec.gate.value_or(defaults->gate());
      if (params.window > metadata.horizon()) {
        return InvalidArgumentError("method '" + spec.key + "': window " + std::to_string(params.window) +
                                    " exceeds the horizon H = " + std::to_string(metadata.horizon()));
      }
      if (params.dims != "all" && !IsIndexList(params.dims) &&
          metadata.dim_groups().find(params.dims) == metadata.dim_groups().end()) {
        std::string groups;
        for (const auto& [name, group] : metadata.dim_groups()) {
          groups += (groups.empty() ? "" : ", ") + name;
        }
        return InvalidArgumentError("method '" + spec.key + "': the model has no dim group '" + params.dims +
                                    "' (it has: " + (groups.empty() ? "none" : groups) + ")");
      }
      if (IsIndexList(params.dims)) {
        for (std::string_view index : SplitTokens(params.dims)) {
          if (std::atoi(std::string(index).c_str()) >= metadata.real_action_dim()) {
            return InvalidArgumentError(
                "method '" + spec.key + "': dim " + std::string(index) +
                " is not below real_action_dim = " + std::to_string(metadata.real_action_dim()));
          }
        }
      }
      break;
    }
    case MethodKind::kRtc:
    case MethodKind::kRtcNoJacobian:
      params.beta = spec.beta.value_or(defaults->beta());
      params.schedule = !spec.schedule.empty() ? spec.schedule : defaults->schedule();
      break;
    case MethodKind::kBid:
      params.num_candidates = spec.num_candidates.value_or(defaults->num_candidates());
      params.schedule = !spec.schedule.empty() ? spec.schedule : defaults->schedule();
      break;
    case MethodKind::kActTe: params.ensemble_k = spec.ensemble_k.value_or(kDefaultEnsembleK); break;
  }
  return params;
}

Result<EvalPlan> BuildEvalPlan(const std::vector<MethodSpec>& requested, const std::vector<Ablation>& ablations,
                               int episodes_per_task, int ablation_episodes_per_task,
                               const seam::v1::ModelMetadata& metadata) {
  EvalPlan plan;
  const auto add = [&](const MethodSpec& spec, int episodes, const std::string& group) -> Status {
    SEAM_ASSIGN_OR_RETURN(EffectiveParams params, ResolveParams(spec, metadata));
    for (PlannedMethod& existing : plan.methods) {
      if (existing.params == params) {
        existing.episodes_per_task = std::max(existing.episodes_per_task, episodes);
        bool has_group = false;
        for (const std::string& g : existing.groups) has_group = has_group || g == group;
        if (!has_group) existing.groups.push_back(group);
        return Status::Ok();
      }
    }
    plan.methods.push_back({spec, std::move(params), episodes, {group}});
    return Status::Ok();
  };
  for (const MethodSpec& spec : requested) {
    // Requested rows stay separate even when two resolve alike: the user named both.
    SEAM_ASSIGN_OR_RETURN(EffectiveParams params, ResolveParams(spec, metadata));
    plan.methods.push_back({spec, std::move(params), episodes_per_task, {"main"}});
  }
  for (Ablation ablation : ablations) {
    const std::string group(AblationName(ablation));
    MethodSpec baseline;
    baseline.key = "baseline";
    SEAM_RETURN_IF_ERROR(add(baseline, ablation_episodes_per_task, group));
    for (const MethodSpec& spec : AblationSpecs(ablation)) {
      SEAM_RETURN_IF_ERROR(add(spec, ablation_episodes_per_task, group));
    }
  }
  return plan;
}

const seam::v1::ModelMetadata& MetadataFor(const EvalPlan& plan, const PlannedMethod& method,
                                           const seam::v1::ModelMetadata& run_metadata) {
  if (method.model_version == 0) return run_metadata;
  const auto it = plan.version_metadata.find(method.model_version);
  return it != plan.version_metadata.end() ? it->second : run_metadata;
}

Result<std::vector<int64_t>> ParseModelVersions(std::string_view text) {
  const std::string whole(text);
  if (Trim(text).empty()) return InvalidArgumentError("--model-versions is empty");
  const auto bad = [&whole](const std::string& what) {
    return InvalidArgumentError("--model-versions '" + whole + "': " + what);
  };
  std::vector<int64_t> versions;
  for (std::string_view token : SplitTokens(text)) {
    const std::string value(token);
    // Digits only: strtoll would also take "+12" or " 12".
    const bool digits = !value.empty() && value.find_first_not_of("0123456789") == std::string::npos;
    errno = 0;
    const long long version = digits ? std::strtoll(value.c_str(), nullptr, 10) : 0;
    if (!digits || errno != 0 || version < 1) {
      return bad("'" + value + "' is not a positive integer");
    }
    if (std::find(versions.begin(), versions.end(), version) != versions.end()) {
      return bad("version " + value + " is listed twice");
    }
    versions.push_back(version);
  }
  return versions;
}

std::string VersionedKey(std::string_view key, int64_t version) {
  return std::string(key) + "@v" + std::to_string(version);
}

Result<EvalPlan> BuildVersionedPlan(const std::vector<MethodSpec>& requested, const std::vector<Ablation>& ablations,
                                    int episodes_per_task, int ablation_episodes_per_task,
                                    const std::vector<std::pair<int64_t, seam::v1::ModelMetadata>>& versions) {
  EvalPlan plan;
  for (const auto& [version, metadata] : versions) {
    Result<EvalPlan> one = BuildEvalPlan(requested, ablations, episodes_per_task, ablation_episodes_per_task, metadata);
    if (!one.ok()) return one.status().WithContext("model version " + std::to_string(version));
    for (PlannedMethod& method : one->methods) {
      method.spec.key = VersionedKey(method.spec.key, version);
      method.model_version = version;
      plan.methods.push_back(std::move(method));
    }
    plan.version_metadata[version] = metadata;
  }
  return plan;
}

}  // namespace seam::eval
