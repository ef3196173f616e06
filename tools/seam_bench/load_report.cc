#include "tools/seam_bench/load_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <map>
#include <numeric>
#include <set>
#include <sstream>

namespace seam::load {
namespace {

double Mean(const std::vector<double>& values) {
  if (values.empty()) return 0.0;
  return std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size());
}

nlohmann::ordered_json LatencyJson(const LatencySummary& s) {
  return {{"mean_ms", s.mean_ms}, {"min_ms", s.min_ms}, {"p50_ms", s.p50_ms}, {"p90_ms", s.p90_ms},
          {"p95_ms", s.p95_ms},   {"p99_ms", s.p99_ms}, {"max_ms", s.max_ms}};
}

template <typename Pairs, typename Count>
std::string JoinPairs(const Pairs& pairs, Count count) {
  std::string out;
  for (const auto& [name, value] : pairs) {
    if (!out.empty()) out += ';';
    out += name + "=" + std::to_string(count(value));
  }
  return out;
}

std::string Fixed(double value, int digits) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.*f", digits, value);
  return text;
}

}  // namespace

const char* const kCsvColumns =
    "concurrency,wall_s,requests,ok,errors,throughput_rps,request_rps,mean_ms,min_ms,p50_ms,"
    "p90_ms,p95_ms,p99_ms,max_ms,server_queue_ms,server_preprocess_ms,server_prefix_ms,"
    "server_denoise_ms,server_guidance_ms,server_total_ms,client_overhead_ms,warmup_requests,"
    "status_codes,methods";

double Percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0.0;
  const double clamped = std::clamp(p, 0.0, 100.0);
  const double h = static_cast<double>(sorted.size() - 1) * clamped / 100.0;
  const size_t lo = static_cast<size_t>(std::floor(h));
  const size_t hi = std::min(lo + 1, sorted.size() - 1);
  return sorted[lo] + (h - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

LatencySummary SummarizeLatencies(std::vector<double> values) {
  LatencySummary s;
  if (values.empty()) return s;
  std::sort(values.begin(), values.end());
  s.count = static_cast<int64_t>(values.size());
  s.mean_ms = Mean(values);
  s.min_ms = values.front();
  s.max_ms = values.back();
  s.p50_ms = Percentile(values, 50);
  s.p90_ms = Percentile(values, 90);
  s.p95_ms = Percentile(values, 95);
  s.p99_ms = Percentile(values, 99);
  return s;
}

LevelStats SummarizeLevel(int concurrency, const std::vector<RequestSample>& samples, double wall_s,
                          const std::vector<std::string>& method_order) {
  LevelStats level;
  level.concurrency = concurrency;
  level.wall_s = wall_s;
  level.requests = static_cast<int64_t>(samples.size());

  std::map<int, int64_t> codes;
  std::vector<std::string> order = method_order;
  for (const RequestSample& s : samples) {
    if (std::find(order.begin(), order.end(), s.method) == order.end()) order.push_back(s.method);
  }
  std::vector<std::vector<double>> method_latencies(order.size());
  for (const std::string& name : order) level.methods.emplace_back(name, MethodStats{});

  // Versions in ascending order, with each one's OK latencies and code counts.
  std::map<int64_t, VersionStats> versions;
  std::map<int64_t, std::vector<double>> version_latencies;
  std::map<int64_t, std::map<int, int64_t>> version_codes;
  for (const RequestSample& s : samples) {
    const bool ok = s.code == StatusCode::kOk;
    const int64_t version = ok ? s.model_version : s.requested_version;
    VersionStats& v = versions[version];
    ++v.requests;
    ++(ok ? v.ok : v.errors);
    ++version_codes[version][static_cast<int>(s.code)];
    if (ok) version_latencies[version].push_back(s.latency_ms);
    ++versions[s.requested_version].requested;
    if (ok && s.requested_version != 0 && s.model_version != s.requested_version) ++level.version_mismatches;
  }
  for (auto& [version, v] : versions) {
    for (const auto& [code, count] : version_codes[version]) {
      v.status_codes.emplace_back(std::string(StatusCodeName(static_cast<StatusCode>(code))), count);
    }
    v.latency = SummarizeLatencies(std::move(version_latencies[version]));
    level.versions.emplace_back(version, std::move(v));
  }

  std::vector<double> latencies;
  std::vector<double> overheads;
  double queue = 0, preprocess = 0, prefix = 0, denoise = 0, guidance = 0, total = 0, batch = 0;
  for (const RequestSample& s : samples) {
    ++codes[static_cast<int>(s.code)];
    const size_t m = static_cast<size_t>(std::find(order.begin(), order.end(), s.method) - order.begin());
    MethodStats& method = level.methods[m].second;
    ++method.requests;
    if (s.code != StatusCode::kOk) continue;
    ++level.ok;
    ++method.ok;
    if (s.guidance_skipped) ++method.guidance_skipped;
    latencies.push_back(s.latency_ms);
    overheads.push_back(s.latency_ms - static_cast<double>(s.server.total) / 1000.0);
    method_latencies[m].push_back(s.latency_ms);
    queue += static_cast<double>(s.server.queue);
    preprocess += static_cast<double>(s.server.preprocess);
    prefix += static_cast<double>(s.server.prefix);
    denoise += static_cast<double>(s.server.denoise);
    guidance += static_cast<double>(s.server.guidance);
    total += static_cast<double>(s.server.total);
    batch += static_cast<double>(s.server.batch_size);
  }
  level.errors = level.requests - level.ok;
  for (const auto& [code, count] : codes) {
    level.status_codes.emplace_back(std::string(StatusCodeName(static_cast<StatusCode>(code))), count);
  }
  for (size_t m = 0; m < order.size(); ++m) {
    level.methods[m].second.latency = SummarizeLatencies(std::move(method_latencies[m]));
  }
  level.latency = SummarizeLatencies(std::move(latencies));
  level.client_overhead = SummarizeLatencies(std::move(overheads));
  if (level.ok > 0) {
    const double us_to_mean_ms = 1.0 / (1000.0 * static_cast<double>(level.ok));
    level.server = ServerBreakdown{queue * us_to_mean_ms,
                                   preprocess * us_to_mean_ms,
                                   prefix * us_to_mean_ms,
                                   denoise * us_to_mean_ms,
                                   guidance * us_to_mean_ms,
                                   total * us_to_mean_ms,
                                   batch / static_cast<double>(level.ok)};
    level.client_overhead_ms = level.latency.mean_ms - level.server.total_ms;
  }
  if (wall_s > 0) {
    level.throughput_rps = static_cast<double>(level.ok) / wall_s;
    level.request_rps = static_cast<double>(level.requests) / wall_s;
  }
  return level;
}

std::string LevelsTable(const std::vector<LevelStats>& levels) {
  std::ostringstream out;
  out << "| concurrency | requests | ok | errors | throughput req/s | mean ms | p50 ms | p90 ms "
         "| p95 ms | p99 ms | max ms | server queue ms | prefix ms | denoise ms | server total ms "
         "| batch | status codes |\n";
  out << "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: "
         "| ---: | ---: | ---: | ---: | --- |\n";
  for (const LevelStats& l : levels) {
    std::string codes;
    for (const auto& [name, count] : l.status_codes) {
      if (!codes.empty()) codes += ", ";
      codes += name + " " + std::to_string(count);
    }
    const LatencySummary& t = l.latency;
    out << "| " << l.concurrency << " | " << l.requests << " | " << l.ok << " | " << l.errors << " | "
        << Fixed(l.throughput_rps, 2) << " | " << Fixed(t.mean_ms, 2) << " | " << Fixed(t.p50_ms, 2) << " | "
        << Fixed(t.p90_ms, 2) << " | " << Fixed(t.p95_ms, 2) << " | " << Fixed(t.p99_ms, 2) << " | "
        << Fixed(t.max_ms, 2) << " | " << Fixed(l.server.queue_ms, 2) << " | " << Fixed(l.server.prefix_ms, 2) << " | "
        << Fixed(l.server.denoise_ms, 2) << " | " << Fixed(l.server.total_ms, 2) << " | "
        << Fixed(l.server.batch_size, 2) << " | " << (codes.empty() ? "-" : codes) << " |\n";
  }
  const std::string versions = VersionsTable(levels);
  if (!versions.empty()) out << "\n" << versions;
  return out.str();
}

std::string FirstErrorsText(const std::vector<LevelStats>& levels) {
  std::ostringstream out;
  for (const LevelStats& l : levels) {
    if (l.first_errors.empty()) continue;
    out << "concurrency " << l.concurrency << ":\n";
    for (const LevelStats::FirstError& e : l.first_errors) {
      out << "  " << e.code << " (" << e.count << (e.count == 1 ? " request): " : " requests): ") << e.message << "\n";
    }
  }
  return out.str();
}

bool EveryRequestFailed(const std::vector<LevelStats>& levels) {
  int64_t sent = 0, ok = 0;
  for (const LevelStats& l : levels) {
    sent += l.requests + l.warmup_requests;
    ok += l.ok + (l.warmup_requests - l.warmup_errors);
  }
  return sent > 0 && ok == 0;
}

std::string VersionsTable(const std::vector<LevelStats>& levels) {
  // Failed requests that named no version count as 0 next to the version that answered the
  // rest: that alone is one version, not a comparison worth a table.
  std::set<int64_t> seen;
  for (const LevelStats& l : levels) {
    for (const auto& entry : l.versions) {
      if (entry.first != 0) seen.insert(entry.first);
    }
  }
  if (seen.size() <= 1) return "";
  std::ostringstream out;
  out << "| concurrency | version | requests | share % | ok | errors | mean ms | p50 ms | p90 ms | p99 ms | max ms "
         "| status codes |\n";
  out << "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |\n";
  for (const LevelStats& l : levels) {
    for (const auto& [version, v] : l.versions) {
      std::string codes;
      for (const auto& [name, count] : v.status_codes)
        codes += (codes.empty() ? "" : ", ") + name + " " + std::to_string(count);
      const double share =
          l.requests > 0 ? 100.0 * static_cast<double>(v.requests) / static_cast<double>(l.requests) : 0.0;
      const LatencySummary& t = v.latency;
      out << "| " << l.concurrency << " | " << (version == 0 ? std::string("unnamed") : std::to_string(version))
          << " | " << v.requests << " | " << Fixed(share, 1) << " | " << v.ok << " | " << v.errors << " | "
          << Fixed(t.mean_ms, 2) << " | " << Fixed(t.p50_ms, 2) << " | " << Fixed(t.p90_ms, 2) << " | "
          << Fixed(t.p99_ms, 2) << " | " << Fixed(t.max_ms, 2) << " | " << (codes.empty() ? "-" : codes) << " |\n";
    }
  }
  return out.str();
}

nlohmann::ordered_json LevelJson(const LevelStats& l) {
  nlohmann::ordered_json j = {
      {"concurrency", l.concurrency}, {"wall_s", l.wall_s},
      {"requests", l.requests},       {"ok", l.ok},
      {"errors", l.errors},           {"throughput_rps", l.throughput_rps},
      {"request_rps", l.request_rps},
  };
  const nlohmann::ordered_json latency = LatencyJson(l.latency);
  for (const auto& [key, value] : latency.items()) j[key] = value;
  nlohmann::ordered_json codes = nlohmann::ordered_json::object();
  for (const auto& [name, count] : l.status_codes) codes[name] = count;
  j["status_codes"] = codes;
  nlohmann::ordered_json methods = nlohmann::ordered_json::object();
  for (const auto& [name, m] : l.methods) {
    methods[name] = {{"requests", m.requests},
                     {"ok", m.ok},
                     {"guidance_skipped", m.guidance_skipped},
                     {"mean_ms", m.latency.mean_ms},
                     {"p50_ms", m.latency.p50_ms},
                     {"p90_ms", m.latency.p90_ms},
                     {"p99_ms", m.latency.p99_ms},
                     {"max_ms", m.latency.max_ms}};
  }
  j["methods"] = methods;
  j["server_mean_ms"] = {{"queue", l.server.queue_ms},       {"preprocess", l.server.preprocess_ms},
                         {"prefix", l.server.prefix_ms},     {"denoise", l.server.denoise_ms},
                         {"guidance", l.server.guidance_ms}, {"total", l.server.total_ms}};
  j["mean_batch_size"] = l.server.batch_size;
  j["client_overhead_ms"] = l.client_overhead_ms;
  j["client_overhead_percentiles_ms"] = {
      {"p50", l.client_overhead.p50_ms}, {"p90", l.client_overhead.p90_ms}, {"p99", l.client_overhead.p99_ms}};
  j["warmup_requests"] = l.warmup_requests;
  j["warmup_errors"] = l.warmup_errors;
  nlohmann::ordered_json versions = nlohmann::ordered_json::object();
  for (const auto& [version, v] : l.versions) {
    nlohmann::ordered_json codes_json = nlohmann::ordered_json::object();
    for (const auto& [name, count] : v.status_codes) codes_json[name] = count;
    nlohmann::ordered_json entry = {{"requests", v.requests},
                                    {"ok", v.ok},
                                    {"errors", v.errors},
                                    {"requested", v.requested},
                                    {"status_codes", codes_json}};
    const nlohmann::ordered_json version_latency = LatencyJson(v.latency);  // items() needs it alive
    for (const auto& [key, value] : version_latency.items()) entry[key] = value;
    versions[std::to_string(version)] = std::move(entry);
  }
  j["versions"] = std::move(versions);
  j["version_mismatches"] = l.version_mismatches;
  nlohmann::ordered_json first_errors = nlohmann::ordered_json::object();
  for (const LevelStats::FirstError& e : l.first_errors) {
    first_errors[e.code] = {{"count", e.count}, {"message", e.message}};
  }
  j["first_errors"] = first_errors;
  return j;
}

nlohmann::ordered_json LoadReportJson(const std::vector<LevelStats>& levels, const nlohmann::ordered_json& settings,
                                      const nlohmann::ordered_json& model, const MachineInfo& machine,
                                      const std::string& date) {
  nlohmann::ordered_json out_levels = nlohmann::ordered_json::array();
  for (const LevelStats& level : levels) out_levels.push_back(LevelJson(level));
  return {
      {"benchmark", "load"}, {"schema_version", 1},
      {"date", date},        {"settings", settings},
      {"model", model},      {"machine", {{"cpu", machine.cpu_model}, {"hardware_threads", machine.hardware_threads}}},
      {"levels", out_levels}};
}

std::string LevelsCsv(const std::vector<LevelStats>& levels) {
  std::ostringstream out;
  out << kCsvColumns << "\n";
  for (const LevelStats& l : levels) {
    const LatencySummary& t = l.latency;
    const ServerBreakdown& s = l.server;
    out << l.concurrency << ',' << Fixed(l.wall_s, 4) << ',' << l.requests << ',' << l.ok << ',' << l.errors << ','
        << Fixed(l.throughput_rps, 4) << ',' << Fixed(l.request_rps, 4) << ',' << Fixed(t.mean_ms, 4) << ','
        << Fixed(t.min_ms, 4) << ',' << Fixed(t.p50_ms, 4) << ',' << Fixed(t.p90_ms, 4) << ',' << Fixed(t.p95_ms, 4)
        << ',' << Fixed(t.p99_ms, 4) << ',' << Fixed(t.max_ms, 4) << ',' << Fixed(s.queue_ms, 4) << ','
        << Fixed(s.preprocess_ms, 4) << ',' << Fixed(s.prefix_ms, 4) << ',' << Fixed(s.denoise_ms, 4) << ','
        << Fixed(s.guidance_ms, 4) << ',' << Fixed(s.total_ms, 4) << ',' << Fixed(l.client_overhead_ms, 4) << ','
        << l.warmup_requests << ',' << JoinPairs(l.status_codes, [](int64_t n) { return n; }) << ','
        << JoinPairs(l.methods, [](const MethodStats& m) { return m.requests; }) << "\n";
  }
  return out.str();
}

}  // namespace seam::load
