#include "server/openpi/openpi_session.h"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <set>
#include <utility>

#include "proto/guidance_methods.h"

namespace seam {
namespace {

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Query-string decoding: "+" is a space and %XX a byte, as browsers and urllib encode.
Result<std::string> PercentDecoded(std::string_view text, std::string_view what) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '+') {
      out.push_back(' ');
    } else if (text[i] == '%') {
      const int hi = i + 2 < text.size() ? HexValue(text[i + 1]) : -1;
      const int lo = hi >= 0 ? HexValue(text[i + 2]) : -1;
      if (lo < 0) return InvalidArgumentError(std::string(what) + ": a '%' that is not followed by two hex digits");
      out.push_back(static_cast<char>(hi * 16 + lo));
      i += 2;
    } else {
      out.push_back(text[i]);
    }
  }
  return out;
}

Result<int> ParseInt(const std::string& value, std::string_view key, int min, int max) {
  int parsed = 0;
  const auto [end, error] = std::from_chars(value.data(), value.data() + value.size(), parsed);
  if (error != std::errc() || end != value.data() + value.size() || parsed < min || parsed > max) {
    return InvalidArgumentError("URI option '" + std::string(key) + "' must be an integer in [" + std::to_string(min) +
                                ", " + std::to_string(max) + "], got '" + value + "'");
  }
  return parsed;
}

Result<double> ParseDouble(const std::string& value, std::string_view key, double min, double max) {
  errno = 0;
  char* end = nullptr;
  const double parsed = value.empty() ? NAN : std::strtod(value.c_str(), &end);
  if (value.empty() || end != value.c_str() + value.size() || errno != 0 || !std::isfinite(parsed) || parsed < min ||
      parsed > max) {
    return InvalidArgumentError("URI option '" + std::string(key) + "' must be a number in [" + std::to_string(min) +
                                ", " + std::to_string(max) + "], got '" + value + "'");
  }
  return parsed;
}

}  // namespace

Result<seam::v1::GuidanceMethod> OpenpiMethodFromName(std::string_view name, std::string_view key) {
  if (const GuidanceMethodInfo* m = FindServerGuidanceMethod(name)) return m->method;
  return InvalidArgumentError(std::string(key) + ": unknown method '" + std::string(name) +
                              "' (known: " + JoinedGuidanceMethodNames() + ")");
}

Result<OpenpiConnectionOptions> ParseOpenpiQuery(std::string_view target) {
  OpenpiConnectionOptions options;
  const size_t question = target.find('?');
  if (question == std::string_view::npos) return options;
  std::string_view query = target.substr(question + 1);
  std::set<std::string> seen;
  while (!query.empty()) {
    const size_t amp = query.find('&');
    const std::string_view pair = query.substr(0, amp);
    query = amp == std::string_view::npos ? std::string_view() : query.substr(amp + 1);
    if (pair.empty()) continue;
    const size_t eq = pair.find('=');
    SEAM_ASSIGN_OR_RETURN(std::string key, PercentDecoded(pair.substr(0, eq), "URI option name"));
    SEAM_ASSIGN_OR_RETURN(std::string value, PercentDecoded(eq == std::string_view::npos ? "" : pair.substr(eq + 1),
                                                            "URI option '" + key + "'"));
    if (!seen.insert(key).second) return InvalidArgumentError("URI option '" + key + "' is given twice");
    if (key == "method") {
      SEAM_RETURN_IF_ERROR(OpenpiMethodFromName(value, "URI option 'method'").status());
      options.method = value;
    } else if (key == "execute") {
      SEAM_ASSIGN_OR_RETURN(options.execute, ParseInt(value, key, 0, 1 << 20));
    } else if (key == "lambda") {
      SEAM_ASSIGN_OR_RETURN(options.lambda, ParseDouble(value, key, 0.0, 0.5));
    } else if (key == "window") {
      SEAM_ASSIGN_OR_RETURN(options.window, ParseInt(value, key, 1, 1 << 20));
    } else if (key == "dims") {
      if (value.empty()) return InvalidArgumentError("URI option 'dims' is empty");
      options.dims = value;
    } else if (key == "profile") {
      if (value != "flat" && value != "linear" && value != "cosine" && value != "exp") {
        return InvalidArgumentError("URI option 'profile' must be flat, linear, cosine or exp, got '" + value + "'");
      }
      options.profile = value;
    } else if (key == "taper") {
      SEAM_ASSIGN_OR_RETURN(options.taper, ParseDouble(value, key, 1e-6, 1e6));
    } else if (key == "start") {
      SEAM_ASSIGN_OR_RETURN(options.window_start, ParseInt(value, key, 0, 1 << 20));
    } else if (key == "schedule") {
      if (value != "linear" && value != "quadratic" && value != "late") {
        return InvalidArgumentError("URI option 'schedule' must be linear, quadratic or late, got '" + value + "'");
      }
      options.schedule = value;
    } else if (key == "late_steps") {
      SEAM_ASSIGN_OR_RETURN(options.late_steps, ParseInt(value, key, 1, 1000));
    } else if (key == "gate") {
      SEAM_ASSIGN_OR_RETURN(options.gate, ParseDouble(value, key, 0.0, 1e6));
    } else if (key == "steps") {
      SEAM_ASSIGN_OR_RETURN(options.steps, ParseInt(value, key, 1, 1000));
    } else if (key == "gap_ms") {
      SEAM_ASSIGN_OR_RETURN(const int gap, ParseInt(value, key, 0, 24 * 3600 * 1000));
      options.gap = std::chrono::milliseconds(gap);
    } else {
      return InvalidArgumentError(
          "unknown URI option '" + key +
          "' (known: method, execute, lambda, window, dims, profile, taper, start, schedule, late_steps, "
          "gate, steps, gap_ms)");
    }
  }
  return options;
}

const char* OpenpiBoundaryName(OpenpiBoundary boundary) {
  switch (boundary) {
    case OpenpiBoundary::kContinue: return "continue";
    case OpenpiBoundary::kFirst: return "first request of the connection";
    case OpenpiBoundary::kReset: return "seam/reset";
    case OpenpiBoundary::kPromptChanged: return "the prompt changed";
    case OpenpiBoundary::kIdleGap: return "idle gap";
  }
  return "continue";
}

OpenpiBoundary OpenpiEpisode::Next(std::string_view prompt, bool reset, Clock::time_point now) {
  OpenpiBoundary boundary = OpenpiBoundary::kContinue;
  if (!started_) {
    boundary = OpenpiBoundary::kFirst;
  } else if (reset) {
    boundary = OpenpiBoundary::kReset;
  } else if (prompt != prompt_) {
    boundary = OpenpiBoundary::kPromptChanged;
  } else if (last_sent_ && now - *last_sent_ > gap_) {
    boundary = OpenpiBoundary::kIdleGap;
  }
  started_ = true;
  prompt_.assign(prompt.data(), prompt.size());
  if (boundary != OpenpiBoundary::kContinue) last_chunk_id_ = 0;
  return boundary;
}

void OpenpiEpisode::ChunkSent(uint64_t chunk_id, Clock::time_point now) {
  last_chunk_id_ = chunk_id;
  last_sent_ = now;
}

Result<OpenpiConnectionSettings> ResolveOpenpiSettings(const OpenpiSessionDefaults& defaults,
                                                       const OpenpiConnectionOptions& uri, int bundle_execute_steps,
                                                       int horizon) {
  OpenpiConnectionSettings s;
  if (uri.method) {
    SEAM_ASSIGN_OR_RETURN(s.method, OpenpiMethodFromName(*uri.method, "URI option 'method'"));
  }
  s.execute_steps = uri.execute.value_or(defaults.execute_steps > 0 ? defaults.execute_steps : bundle_execute_steps);
  if (s.execute_steps > horizon) {
    return InvalidArgumentError(
        (uri.execute ? std::string("URI option 'execute'") : std::string("--openpi-execute-steps")) + " is " +
        std::to_string(s.execute_steps) + ", more than the bundle's horizon " + std::to_string(horizon));
  }
  s.lambda = uri.lambda;
  s.window = uri.window;
  s.dims = uri.dims.value_or("");
  s.profile = uri.profile.value_or("");
  s.taper = uri.taper;
  s.window_start = uri.window_start;
  s.schedule = uri.schedule.value_or("");
  s.late_steps = uri.late_steps;
  s.gate = uri.gate;
  s.steps = uri.steps;
  s.gap = uri.gap.value_or(defaults.episode_gap);
  return s;
}

Result<seam::v1::InferRequest> BuildOpenpiInferRequest(OpenpiDecoded decoded, const OpenpiConnectionSettings& settings,
                                                       const std::string& session_id, uint64_t last_chunk_id,
                                                       int horizon, const std::string& request_id) {
  seam::v1::InferRequest request;
  *request.mutable_observation() = std::move(decoded.observation);
  seam::v1::GuidanceParams* g = request.mutable_guidance();
  if (decoded.seam.method) {
    SEAM_ASSIGN_OR_RETURN(const seam::v1::GuidanceMethod method,
                          OpenpiMethodFromName(*decoded.seam.method, "seam/method"));
    g->set_method(method);
  } else if (settings.method) {
    g->set_method(*settings.method);
  }
  if (settings.lambda) g->set_lambda(*settings.lambda);
  if (settings.window) g->set_window(*settings.window);
  g->set_dims(settings.dims);
  g->set_row_profile(settings.profile);
  if (settings.taper) g->set_taper(*settings.taper);
  if (settings.window_start) g->set_window_start(*settings.window_start);
  g->set_schedule(settings.schedule);
  if (settings.late_steps) g->set_late_steps(*settings.late_steps);
  if (settings.gate) g->set_gate(*settings.gate);
  if (settings.steps) request.set_num_steps(*settings.steps);
  if (decoded.seam.seed) request.set_seed(*decoded.seam.seed);
  const int executed = decoded.seam.executed.value_or(settings.execute_steps);
  if (executed > horizon) {
    return InvalidArgumentError("seam/executed: " + std::to_string(executed) + " is more than the chunk's " +
                                std::to_string(horizon) + " actions");
  }
  if (!session_id.empty()) {
    seam::v1::SessionProgress* progress = request.mutable_session();
    progress->set_session_id(session_id);
    progress->set_chunk_id(last_chunk_id);
    progress->set_executed_actions(last_chunk_id == 0 ? 0 : executed);
  }
  request.set_request_id(request_id);
  return request;
}

}  // namespace seam
