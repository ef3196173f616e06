#include "server/service/request_validator.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "proto/guidance_methods.h"
#include "server/guidance/bid_selection.h"

namespace seam {
namespace {

constexpr int kMaxImageSide = 4096;
constexpr size_t kMaxEncodedImageBytes = 32u << 20;
constexpr size_t kMaxPromptBytes = 8192;
constexpr size_t kMaxTensorElements = size_t{1} << 32;  // above any message's bytes (1 GiB max)

std::string ShapeText(const seam::v1::Tensor& t) {
  std::string s = "[";
  for (int i = 0; i < t.shape_size(); ++i) s += (i ? ", " : "") + std::to_string(t.shape(i));
  return s + "]";
}

size_t DtypeSize(seam::v1::DataType dtype) {
  switch (dtype) {
    case seam::v1::DATA_TYPE_UINT8: return 1;
    case seam::v1::DATA_TYPE_FLOAT32: return 4;
    case seam::v1::DATA_TYPE_FLOAT64: return 8;
    case seam::v1::DATA_TYPE_INT64: return 8;
    default: return 0;
  }
}

// Checks dtype, rank, that each dim is positive and that the byte length matches.
Status CheckTensor(const seam::v1::Tensor& t, const std::string& field, int rank,
                   std::initializer_list<seam::v1::DataType> dtypes, const std::string& expected) {
  bool dtype_ok = false;
  for (auto d : dtypes) dtype_ok = dtype_ok || t.dtype() == d;
  if (!dtype_ok) {
    return InvalidArgumentError(field + ": dtype " + seam::v1::DataType_Name(t.dtype()) +
                                " is not accepted; expected " + expected);
  }
  if (t.shape_size() != rank) {
    return InvalidArgumentError(field + ": shape " + ShapeText(t) + " has rank " + std::to_string(t.shape_size()) +
                                "; expected " + expected);
  }
  size_t elements = 1;
  for (int i = 0; i < rank; ++i) {
    if (t.shape(i) <= 0 || t.shape(i) > (1 << 24)) {
      return InvalidArgumentError(field + ": shape " + ShapeText(t) + " has an empty or huge dimension");
    }
    elements *= static_cast<size_t>(t.shape(i));
    // Three dims of 2^24 would wrap size_t to a small product that an empty buffer
    // matches; no tensor larger than a gRPC message can be real anyway.
    if (elements > kMaxTensorElements) {
      return InvalidArgumentError(field + ": shape " + ShapeText(t) + " declares more than " +
                                  std::to_string(kMaxTensorElements) + " elements");
    }
  }
  const size_t expected_bytes = elements * DtypeSize(t.dtype());
  if (t.data().size() != expected_bytes) {
    return InvalidArgumentError(field + ": holds " + std::to_string(t.data().size()) + " bytes but shape " +
                                ShapeText(t) + " of " + seam::v1::DataType_Name(t.dtype()) + " needs " +
                                std::to_string(expected_bytes));
  }
  return Status::Ok();
}

// A float as the errors quote it: enough digits to tell 3e+38 from the float32 limit.
std::string FloatText(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.6g", v);
  return text;
}

// "[-1e+06, 1e+06]", the range the errors name.
std::string NormalizedRangeText() {
  return "[-" + FloatText(kMaxNormalizedMagnitude) + ", " + FloatText(kMaxNormalizedMagnitude) + "]";
}

// float32 or float64 data as doubles, refusing NaN and Inf (and naming the index).
Result<std::vector<double>> FiniteValues(const seam::v1::Tensor& t, const std::string& field) {
  const size_t n = t.data().size() / DtypeSize(t.dtype());
  std::vector<double> out(n);
  const char* data = t.data().data();
  for (size_t i = 0; i < n; ++i) {
    if (t.dtype() == seam::v1::DATA_TYPE_FLOAT32) {
      float v;
      std::memcpy(&v, data + 4 * i, 4);
      out[i] = v;
    } else {
      std::memcpy(&out[i], data + 8 * i, 8);
    }
    if (!std::isfinite(out[i])) {
      return InvalidArgumentError(field + ": element " + std::to_string(i) + " is not finite");
    }
  }
  return out;
}

Status ValidateImages(const seam::v1::Observation& obs, const BundleManifest& m, RawObservation& out) {
  std::set<std::string> seen;
  for (int i = 0; i < obs.images_size(); ++i) {
    const auto& image = obs.images(i);
    const std::string field = "observation.images[" + std::to_string(i) + "]";
    if (std::find(m.cameras.begin(), m.cameras.end(), image.camera()) == m.cameras.end()) {
      std::string names;
      for (const auto& c : m.cameras) names += (names.empty() ? "" : ", ") + c;
      return InvalidArgumentError(field + ".camera '" + image.camera() +
                                  "' is not one of the model's cameras: " + names);
    }
    if (!seen.insert(image.camera()).second) {
      return InvalidArgumentError(field + ".camera '" + image.camera() + "' is sent twice");
    }
    RawImage raw;
    raw.camera = image.camera();
    if (image.has_pixels()) {
      const auto& px = image.pixels();
      SEAM_RETURN_IF_ERROR(
          CheckTensor(px, field + ".pixels", 3, {seam::v1::DATA_TYPE_UINT8}, "uint8 [height, width, 3]"));
      if (px.shape(2) != 3) {
        return InvalidArgumentError(field + ".pixels: " + std::to_string(px.shape(2)) +
                                    " channels; expected 3 (RGB) in shape [height, width, 3]");
      }
      if (px.shape(0) > kMaxImageSide || px.shape(1) > kMaxImageSide) {
        return InvalidArgumentError(field + ".pixels: " + ShapeText(px) + " exceeds 4096 pixels per side");
      }
      raw.pixels = reinterpret_cast<const uint8_t*>(px.data().data());
      raw.pixels_size = px.data().size();
      raw.height = px.shape(0);
      raw.width = px.shape(1);
      raw.channels = px.shape(2);
    } else if (image.has_encoded()) {
      if (image.encoded().empty())
        return InvalidArgumentError(field + ".encoded is empty; expected a JPEG or PNG file");
      if (image.encoded().size() > kMaxEncodedImageBytes) {
        return InvalidArgumentError(field + ".encoded is larger than 32 MiB");
      }
      raw.encoded = reinterpret_cast<const uint8_t*>(image.encoded().data());
      raw.encoded_size = image.encoded().size();
    } else {
      return InvalidArgumentError(field + " has neither pixels nor encoded content");
    }
    out.images.push_back(raw);
  }
  return Status::Ok();
}

// The guidance refuses a repeated dim too, but only once there is a tail to guide towards;
// refusing it here gives the same answer with or without a tail, before any queueing.
Status CheckDistinctDims(const std::vector<int>& dims, const std::string& spec, const std::string& field) {
  std::set<int> seen;
  for (int d : dims) {
    if (!seen.insert(d).second) {
      return InvalidArgumentError(field + " '" + spec + "' lists dim " + std::to_string(d) + " twice");
    }
  }
  return Status::Ok();
}

Status CheckBeta(double beta, const std::string& field) {
  if (!std::isfinite(beta) || beta <= 0.0) {
    return InvalidArgumentError(field + " must be a finite number > 0, got " + std::to_string(beta));
  }
  return Status::Ok();
}

Status CheckNumCandidates(int n, const std::string& field) {
  if (n < 1 || n > BidSelector::kMaxCandidates) {
    return InvalidArgumentError(field + " must be in [1, " + std::to_string(BidSelector::kMaxCandidates) + "], got " +
                                std::to_string(n));
  }
  return Status::Ok();
}

Status ValidateSeamSchedules(const seam::v1::GuidanceParams& g, const ServiceDefaults& d, GuidanceRequest& out) {
  out.window_start = g.has_window_start() ? g.window_start() : d.window_start;
  if (out.window_start < 0 || out.window_start >= out.window) {
    return InvalidArgumentError("guidance.window_start must be in [0, window " + std::to_string(out.window) +
                                "), got " + std::to_string(out.window_start));
  }
  out.row_profile = d.row_profile;
  if (!g.row_profile().empty()) {
    SEAM_ASSIGN_OR_RETURN(out.row_profile, ParseVlsRowProfile(g.row_profile(), "guidance.row_profile"));
  }
  out.taper = g.has_taper() ? g.taper() : d.taper;
  if (out.row_profile != VlsRowProfile::kFlat && !(std::isfinite(out.taper) && out.taper > 0.0)) {
    return InvalidArgumentError("guidance.taper must be a finite number of rows > 0 for the '" +
                                std::string(VlsRowProfileName(out.row_profile)) + "' row profile, got " +
                                std::to_string(out.taper));
  }
  out.late_steps = g.has_late_steps() ? g.late_steps() : d.late_steps;
  if (out.seam_schedule == VlsTimeSchedule::kLate && out.late_steps < 1) {
    return InvalidArgumentError("guidance.late_steps must be >= 1 for the 'late' schedule, got " +
                                std::to_string(out.late_steps));
  }
  out.gate = g.has_gate() ? g.gate() : d.gate;
  if (!std::isfinite(out.gate) || out.gate < 0.0) {
    return InvalidArgumentError("guidance.gate must be a finite threshold >= 0 (0 = off), got " +
                                std::to_string(out.gate));
  }
  return Status::Ok();
}

// The service's kind of each wire method (proto/guidance_methods.h names them):
// SEAM_PAPER runs as SEAM with the paper's defaults (PaperSeamDefaults).
constexpr std::pair<seam::v1::GuidanceMethod, GuidanceKind> kKindOfMethod[] = {
    {seam::v1::GUIDANCE_METHOD_NONE, GuidanceKind::kNone},
    {seam::v1::GUIDANCE_METHOD_SEAM, GuidanceKind::kSeam},
    {seam::v1::GUIDANCE_METHOD_SEAM_PAPER, GuidanceKind::kSeam},
    {seam::v1::GUIDANCE_METHOD_RTC, GuidanceKind::kRtc},
    {seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN, GuidanceKind::kRtcNoJacobian},
    {seam::v1::GUIDANCE_METHOD_BID, GuidanceKind::kBid},
};

std::optional<GuidanceKind> GuidanceKindOf(seam::v1::GuidanceMethod method) {
  for (const auto& [m, kind] : kKindOfMethod) {
    if (m == method) return kind;
  }
  return std::nullopt;
}

// "NONE, SEAM, SEAM_PAPER, RTC, RTC_NO_JACOBIAN and BID": the wire names of the table's
// server-side methods, without the enum's prefix.
std::string OfferedWireNames() {
  std::vector<std::string> names;
  for (const GuidanceMethodInfo& m : kGuidanceMethods) {
    if (m.client_side) continue;
    const std::string full = seam::v1::GuidanceMethod_Name(m.method);
    const std::string_view prefix = "GUIDANCE_METHOD_";
    names.push_back(full.rfind(prefix, 0) == 0 ? full.substr(prefix.size()) : full);
  }
  std::string out;
  for (size_t i = 0; i < names.size(); ++i) {
    out += i == 0 ? "" : (i + 1 == names.size() ? " and " : ", ");
    out += names[i];
  }
  return out;
}

Status ValidateGuidance(const seam::v1::GuidanceParams& g, const BundleManifest& m, const ServiceDefaults& defaults,
                        GuidanceRequest& out) {
  bool paper = false;
  if (g.method() == seam::v1::GUIDANCE_METHOD_UNSPECIFIED) {
    out.method = defaults.method;
  } else if (std::optional<GuidanceKind> kind = GuidanceKindOf(g.method())) {
    out.method = *kind;
    paper = g.method() == seam::v1::GUIDANCE_METHOD_SEAM_PAPER;
  } else {
    return InvalidArgumentError("guidance.method " + std::to_string(g.method()) + " is unknown; this server offers " +
                                OfferedWireNames());
  }
  // SEAM_PAPER fills what the request leaves unset from the paper's setting, not the server's.
  const ServiceDefaults paper_defaults = paper ? PaperSeamDefaults(defaults) : ServiceDefaults{};
  const ServiceDefaults& d = paper ? paper_defaults : defaults;
  out.lambda = g.has_lambda() ? g.lambda() : d.lambda;
  if (!std::isfinite(out.lambda) || out.lambda < 0.0 || out.lambda > 0.5) {
    return InvalidArgumentError("guidance.lambda must be in [0, 0.5], got " + std::to_string(out.lambda));
  }
  out.window = g.has_window() ? g.window() : ResolveAutoWindow(d.window, m.horizon);
  if (out.window < 1 || out.window > m.horizon) {
    return InvalidArgumentError("guidance.window must be in [1, " + std::to_string(m.horizon) + "], got " +
                                std::to_string(out.window));
  }
  out.dims_spec = g.dims().empty() ? d.dims : g.dims();
  Result<std::vector<int>> dims = ResolveGuidedDims(m, out.dims_spec);
  if (!dims.ok()) return dims.status().WithContext("guidance.dims");
  out.dims = std::move(dims).value();
  SEAM_RETURN_IF_ERROR(CheckDistinctDims(out.dims, out.dims_spec, "guidance.dims"));
  out.beta = g.has_beta() ? g.beta() : d.beta;
  SEAM_RETURN_IF_ERROR(CheckBeta(out.beta, "guidance.beta"));
  out.num_candidates = g.has_num_candidates() ? g.num_candidates() : d.num_candidates;
  SEAM_RETURN_IF_ERROR(CheckNumCandidates(out.num_candidates, "guidance.num_candidates"));
  // `schedule` is SEAM's time schedule for SEAM and the prefix-weight schedule for RTC and
  // BID; the baseline ignores it but still refuses a name that is neither.
  out.schedule = d.schedule;
  out.seam_schedule = d.seam_schedule;
  if (!g.schedule().empty()) {
    if (out.method == GuidanceKind::kSeam) {
      SEAM_ASSIGN_OR_RETURN(out.seam_schedule, ParseVlsTimeSchedule(g.schedule(), "guidance.schedule"));
    } else if (out.method == GuidanceKind::kNone) {
      if (!ParseVlsTimeSchedule(g.schedule(), "guidance.schedule").ok()) {
        SEAM_RETURN_IF_ERROR(ParsePrefixSchedule(g.schedule()).status());
      }
    } else {
      SEAM_ASSIGN_OR_RETURN(out.schedule, ParsePrefixSchedule(g.schedule()));
    }
  }
  if (out.method == GuidanceKind::kSeam) SEAM_RETURN_IF_ERROR(ValidateSeamSchedules(g, d, out));
  return Status::Ok();
}

}  // namespace

const char* GuidanceKindName(GuidanceKind kind) {
  // The first wire method of the kind is its own (SEAM before SEAM_PAPER); the table's
  // names are string literals, so data() ends in a NUL.
  for (const auto& [method, k] : kKindOfMethod) {
    if (k == kind) return GuidanceMethodNameOr(method, "unknown").data();
  }
  return "unknown";
}

ServiceDefaults PaperSeamDefaults(const ServiceDefaults& base) {
  ServiceDefaults d = base;
  d.lambda = 0.1;
  d.window = ServiceDefaults::kAutoWindow;
  d.dims = "all";
  d.window_start = 0;
  d.row_profile = VlsRowProfile::kFlat;
  d.taper = 0.0;
  d.seam_schedule = VlsTimeSchedule::kLinear;
  d.late_steps = 0;
  d.gate = 0.0;
  return d;
}

ServiceDefaults RecommendedSeamDefaults(const ServiceDefaults& base) {
  // Chosen on the bifurcation benchmark's development seeds, on both geometries (H = 30 and
  // H = 50), among the settings of scripts/seam_variants.sh: the largest worst-case cut of
  // the boundary jerk among those within a point of the baseline's success
  // (docs/methods.md, "Choosing SEAM's setting"). The reported seeds are disjoint from them.
  ServiceDefaults d = PaperSeamDefaults(base);
  d.lambda = 0.3;
  d.row_profile = VlsRowProfile::kExponential;
  d.taper = 5.0;
  d.gate = 0.3;
  return d;
}

std::optional<GuidanceKind> GuidanceKindFromName(std::string_view name) {
  for (GuidanceKind kind : kAllGuidanceKinds) {
    if (name == GuidanceKindName(kind)) return kind;
  }
  return std::nullopt;
}

Status ValidateServiceDefaults(const ServiceDefaults& defaults, const BundleManifest& m) {
  if (!std::isfinite(defaults.lambda) || defaults.lambda < 0.0 || defaults.lambda > 0.5) {
    return InvalidArgumentError("--lambda must be in [0, 0.5], got " + std::to_string(defaults.lambda));
  }
  if (const int window = ResolveAutoWindow(defaults.window, m.horizon); window < 1 || window > m.horizon) {
    return InvalidArgumentError("--window must be in [1, " + std::to_string(m.horizon) + "]");
  }
  Result<std::vector<int>> dims = ResolveGuidedDims(m, defaults.dims);
  if (!dims.ok()) return dims.status().WithContext("--dims");
  SEAM_RETURN_IF_ERROR(CheckDistinctDims(*dims, defaults.dims, "--dims"));
  SEAM_RETURN_IF_ERROR(CheckBeta(defaults.beta, "--rtc-beta"));
  SEAM_RETURN_IF_ERROR(CheckNumCandidates(defaults.num_candidates, "--bid-candidates"));
  if (const int window = ResolveAutoWindow(defaults.window, m.horizon);
      defaults.window_start < 0 || defaults.window_start >= window) {
    return InvalidArgumentError("--seam-window-start must be in [0, window " + std::to_string(window) + "), got " +
                                std::to_string(defaults.window_start));
  }
  if (defaults.row_profile != VlsRowProfile::kFlat && !(std::isfinite(defaults.taper) && defaults.taper > 0.0)) {
    return InvalidArgumentError("--seam-taper must be > 0 rows for the '" +
                                std::string(VlsRowProfileName(defaults.row_profile)) + "' profile, got " +
                                std::to_string(defaults.taper));
  }
  if (defaults.seam_schedule == VlsTimeSchedule::kLate && defaults.late_steps < 1) {
    return InvalidArgumentError("--seam-late-steps must be >= 1 for the 'late' schedule, got " +
                                std::to_string(defaults.late_steps));
  }
  if (!std::isfinite(defaults.gate) || defaults.gate < 0.0) {
    return InvalidArgumentError("--seam-gate must be a finite threshold >= 0, got " + std::to_string(defaults.gate));
  }
  return Status::Ok();
}

Result<InferenceRequest> ValidateInferRequest(const seam::v1::InferRequest& request, const BundleManifest& m,
                                              const ServiceDefaults& defaults) {
  InferenceRequest out;
  out.request_id = request.request_id().substr(0, 128);
  if (!request.has_observation()) return InvalidArgumentError("observation is missing");
  const auto& obs = request.observation();
  SEAM_RETURN_IF_ERROR(ValidateImages(obs, m, out.observation));

  if (m.state_dim > 0) {
    if (!obs.has_state()) {
      return InvalidArgumentError("observation.state is missing; expected float32 [" + std::to_string(m.state_dim) +
                                  "]");
    }
    const std::string expected = "float32 or float64 [" + std::to_string(m.state_dim) + "]";
    SEAM_RETURN_IF_ERROR(CheckTensor(obs.state(), "observation.state", 1,
                                     {seam::v1::DATA_TYPE_FLOAT32, seam::v1::DATA_TYPE_FLOAT64}, expected));
    if (obs.state().shape(0) != m.state_dim) {
      return InvalidArgumentError("observation.state: shape " + ShapeText(obs.state()) + "; expected " + expected);
    }
    SEAM_ASSIGN_OR_RETURN(out.observation.state, FiniteValues(obs.state(), "observation.state"));
  }
  if (obs.prompt().size() > kMaxPromptBytes) {
    return InvalidArgumentError("observation.prompt is " + std::to_string(obs.prompt().size()) +
                                " bytes; at most 8192 are accepted");
  }
  out.observation.prompt = obs.prompt();

  if (request.has_previous_tail()) {
    const auto& tail = request.previous_tail();
    const std::string expected = "float32 [L, " + std::to_string(m.real_action_dim) +
                                 "] with 1 <= L <= " + std::to_string(m.horizon) + ", robot units";
    SEAM_RETURN_IF_ERROR(CheckTensor(tail, "previous_tail", 2, {seam::v1::DATA_TYPE_FLOAT32}, expected));
    if (tail.shape(0) > m.horizon || tail.shape(1) != m.real_action_dim) {
      return InvalidArgumentError("previous_tail: shape " + ShapeText(tail) + " does not match " + expected);
    }
    SEAM_ASSIGN_OR_RETURN(std::vector<double> values, FiniteValues(tail, "previous_tail"));
    out.tail.assign(values.begin(), values.end());
    out.tail_rows = static_cast<int>(tail.shape(0));
  } else if (request.has_session()) {
    const auto& s = request.session();
    if (s.session_id().empty()) return InvalidArgumentError("session.session_id is empty");
    if (s.executed_actions() < 0 || s.executed_actions() > m.horizon) {
      return InvalidArgumentError("session.executed_actions must be in [0, " + std::to_string(m.horizon) + "], got " +
                                  std::to_string(s.executed_actions()));
    }
    out.session = SessionRef{s.session_id(), s.chunk_id(), s.executed_actions()};
  }

  SEAM_RETURN_IF_ERROR(ValidateGuidance(request.guidance(), m, defaults, out.guidance));

  out.inference_delay = request.has_inference_delay() ? request.inference_delay() : 0;
  const int max_delay = out.tail.empty() ? m.horizon : out.tail_rows;
  if (out.inference_delay < 0 || out.inference_delay > max_delay) {
    return InvalidArgumentError("inference_delay must be in [0, " + std::to_string(max_delay) + "] (" +
                                (out.tail.empty() ? "the horizon" : "the previous_tail's rows") + "), got " +
                                std::to_string(out.inference_delay));
  }

  if (request.has_initial_noise()) {
    const auto& noise = request.initial_noise();
    const std::string expected = "float32 [" + std::to_string(m.horizon) + ", " + std::to_string(m.action_dim) + "]";
    SEAM_RETURN_IF_ERROR(CheckTensor(noise, "initial_noise", 2, {seam::v1::DATA_TYPE_FLOAT32}, expected));
    if (noise.shape(0) != m.horizon || noise.shape(1) != m.action_dim) {
      return InvalidArgumentError("initial_noise: shape " + ShapeText(noise) + "; expected " + expected);
    }
    SEAM_ASSIGN_OR_RETURN(std::vector<double> values, FiniteValues(noise, "initial_noise"));
    for (size_t i = 0; i < values.size(); ++i) {
      if (std::fabs(values[i]) > kMaxNormalizedMagnitude) {
        return InvalidArgumentError("initial_noise: element " + std::to_string(i) + " = " + FloatText(values[i]) +
                                    " is outside " + NormalizedRangeText() +
                                    "; the initial noise is in the model's normalized space (standard normal)");
      }
    }
    out.initial_noise.assign(values.begin(), values.end());
  } else if (request.noise_case() == seam::v1::InferRequest::kSeed) {
    out.seed = request.seed();
  }

  out.num_steps = request.has_num_steps() ? request.num_steps() : m.default_num_steps;
  if (out.num_steps < 1 || out.num_steps > defaults.max_num_steps) {
    return InvalidArgumentError("num_steps must be in [1, " + std::to_string(defaults.max_num_steps) + "], got " +
                                std::to_string(out.num_steps));
  }
  return out;
}

Result<std::vector<float>> NormalizePreviousTail(const std::vector<float>& tail, int rows,
                                                 const QuantileNormalizer& actions) {
  std::vector<float> normalized = tail;
  // Row by row: the normalizer maps one action vector and passes extra entries through.
  const size_t dims = normalized.size() / static_cast<size_t>(std::max(rows, 1));
  for (size_t start = 0, row = 0; dims > 0 && start + dims <= normalized.size(); start += dims, ++row) {
    const std::string field = "previous_tail[" + std::to_string(row) + "]";
    SEAM_RETURN_IF_ERROR(actions.Normalize(normalized.data() + start, dims, field));
    for (size_t d = 0; d < dims; ++d) {
      const float y = normalized[start + d];
      if (std::fabs(y) <= kMaxNormalizedMagnitude) continue;
      std::string stats;
      if (d < actions.dims()) {
        stats = " (the bundle maps this dim's q01 " + FloatText(actions.q01()[d]) + " .. q99 " +
                FloatText(actions.q99()[d]) + " to [-1, 1])";
      }
      return InvalidArgumentError(field + "[" + std::to_string(d) + "] = " + FloatText(tail[start + d]) +
                                  " normalizes to " + FloatText(y) + ", outside " + NormalizedRangeText() +
                                  ", the range the model accepts" + stats + "; previous_tail is in robot units");
    }
  }
  return normalized;
}

}  // namespace seam
