// Load-test statistics and reports for `seam-bench load`: what one concurrency level
// measured, summarized, and written as a table, JSON and CSV.
//
// Contract
// - Input: one RequestSample per measured request (warm-up requests never get here): the
//   method it asked for, its status code, the client-observed latency in milliseconds
//   (steady clock, from just before PolicyClient::Infer or OpenpiTransport::Infer to its
//   return, so serialization, the wire and any retries are included) and, for OK replies,
//   the server's ServerTiming in microseconds (over openpi, the total only) and whether the
//   requested guidance was skipped.
// - SummarizeLevel:
//     requests = samples; ok = samples with code OK; errors = requests − ok;
//     throughput_rps = ok / wall_s, request_rps = requests / wall_s, where wall_s is the
//       measured window (the generator's: from the moment every robot finished its
//       warm-up to the last robot's stop); 0 when wall_s <= 0;
//     latency (mean, min, p50, p90, p95, p99, max; ms) over OK samples only, so a fast
//       RESOURCE_EXHAUSTED does not flatter the percentiles; errors are counted instead;
//     status_codes: samples per gRPC code name ("OK", "RESOURCE_EXHAUSTED", ...), codes
//       with no samples left out;
//     methods: per method name, in `method_order` (names not listed follow in order of
//       first appearance): requests, ok, guidance skipped and the OK latency summary;
//     server: the arithmetic mean over OK samples of each ServerTiming field, in ms;
//       client_overhead_ms = mean latency − mean server total (serialization + wire);
//     client_overhead: the latency summary of (latency − server total) per OK request, so a
//       transport's overhead has percentiles of its own, free of the model's variance;
//     versions: per model version, ascending. An OK sample counts for the version that
//       answered (InferResponse.model_version), a failed one for the version its request
//       named (nothing answered it); 0 = neither (a request that named none and failed, or
//       a server that does not say). Each: requests, ok, errors, its status codes, the OK
//       latency summary, and `requested` = samples whose request named it (so a mix's
//       draws can be checked against its weights);
//     version_mismatches: OK samples that named a version and were answered by another.
// - Percentiles: linear interpolation between closest ranks (NumPy's default "linear",
//   Hyndman–Fan type 7). For sorted x_0 <= ... <= x_{n−1} and p in [0, 100], h = (n − 1)·p/100
//   and P(p) = x_⌊h⌋ + (h − ⌊h⌋)·(x_⌊h⌋+1 − x_⌊h⌋); P(0) = min, P(100) = max. No samples: 0.
// - Output: LevelsTable (Markdown, one row per level, then a row per level and version when
//   the run saw more than one version other than 0), LevelJson / LoadReportJson (schema in
//   LoadReportJson's comment) and LevelsCsv (a header and one row per level).
// Thread-safety: pure functions on values; safe from any thread.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "tools/common/machine_info.h"
#include "common/status.h"

namespace seam::load {

// ServerTiming of one reply, in µs as the proto carries it.
struct ServerTimingUs {
  int64_t queue = 0;
  int64_t preprocess = 0;
  int64_t prefix = 0;
  int64_t denoise = 0;
  int64_t guidance = 0;
  int64_t total = 0;
  int batch_size = 0;  // requests that shared the prefix pass (0: a server that does not say)
};

struct RequestSample {
  std::string method;             // "baseline", "seam", "rtc", "rtc-nojac", "bid"
  int64_t requested_version = 0;  // the model_version the request named (0 = none)
  int64_t model_version = 0;      // OK samples: the version that answered (0 = not said)
  StatusCode code = StatusCode::kOk;
  double latency_ms = 0;
  ServerTimingUs server;          // OK samples only
  bool guidance_skipped = false;  // OK samples: the server did not apply the method asked for
};

struct LatencySummary {
  int64_t count = 0;
  double mean_ms = 0, min_ms = 0, p50_ms = 0, p90_ms = 0, p95_ms = 0, p99_ms = 0, max_ms = 0;
};

struct MethodStats {
  int64_t requests = 0;
  int64_t ok = 0;
  int64_t guidance_skipped = 0;
  LatencySummary latency;
};

struct VersionStats {
  int64_t requests = 0;  // samples counted for this version (see the contract)
  int64_t ok = 0;
  int64_t errors = 0;
  int64_t requested = 0;                                      // samples whose request named this version
  std::vector<std::pair<std::string, int64_t>> status_codes;  // sorted by code number
  LatencySummary latency;                                     // over its OK samples
};

// Means over OK replies, in ms.
struct ServerBreakdown {
  double queue_ms = 0, preprocess_ms = 0, prefix_ms = 0, denoise_ms = 0, guidance_ms = 0, total_ms = 0;
  double batch_size = 0;  // mean rows per batch as replies saw it (a batch of b counts b times)
};

struct LevelStats {
  int concurrency = 0;
  double wall_s = 0;
  int64_t requests = 0;
  int64_t ok = 0;
  int64_t errors = 0;
  double throughput_rps = 0;
  double request_rps = 0;
  LatencySummary latency;
  std::vector<std::pair<std::string, int64_t>> status_codes;  // sorted by code number
  std::vector<std::pair<std::string, MethodStats>> methods;
  ServerBreakdown server;
  double client_overhead_ms = 0;
  LatencySummary client_overhead;                          // per OK request: latency − server total
  std::vector<std::pair<int64_t, VersionStats>> versions;  // ascending version
  int64_t version_mismatches = 0;
  // Filled by the generator, not by SummarizeLevel: warm-up requests left out of the above.
  int64_t warmup_requests = 0;
  int64_t warmup_errors = 0;
  // Filled by the generator: per status code of a failed request (warm-up included), how
  // many failed with it and the first one's message, in code order. Why, not only how many.
  struct FirstError {
    std::string code;  // "INVALID_ARGUMENT", ...
    int64_t count = 0;
    std::string message;
  };
  std::vector<FirstError> first_errors;
};

// Linear-interpolation percentile (see the contract) of `sorted` (ascending); p in [0, 100].
double Percentile(const std::vector<double>& sorted, double p);

// Mean, min, max and percentiles of `values` (any order).
LatencySummary SummarizeLatencies(std::vector<double> values);

LevelStats SummarizeLevel(int concurrency, const std::vector<RequestSample>& samples, double wall_s,
                          const std::vector<std::string>& method_order = {});

// Markdown table, one row per level: throughput, latency percentiles, errors and the
// server's breakdown; then, when the levels saw more than one version (VersionsTable), a
// blank line and the per-version table. Ends with a newline.
std::string LevelsTable(const std::vector<LevelStats>& levels);
// One row per level and version: requests, share of the level's requests, ok, errors,
// latency percentiles, status codes; version 0 shows as "unnamed". "" unless the levels
// saw more than one version other than 0.
std::string VersionsTable(const std::vector<LevelStats>& levels);

nlohmann::ordered_json LevelJson(const LevelStats& level);

// What failed, for stderr: per level with failed requests, a line "concurrency C:" and then
// per status code "  CODE (N requests): first message". "" when no request failed.
std::string FirstErrorsText(const std::vector<LevelStats>& levels);
// True when requests were sent and not one succeeded, warm-up included: a run that measured
// nothing but errors.
bool EveryRequestFailed(const std::vector<LevelStats>& levels);

// {"benchmark": "load", "schema_version": 1, "date": ISO-8601 UTC,
//  "settings": `settings` (the run's flags, as the command builds them),
//  "model": `model`, "machine": {"cpu", "hardware_threads"},
//  "levels": [LevelJson(level)...]} where each level is
//  {"concurrency", "wall_s", "requests", "ok", "errors", "throughput_rps", "request_rps",
//   "mean_ms", "min_ms", "p50_ms", "p90_ms", "p95_ms", "p99_ms", "max_ms",
//   "status_codes": {"OK": n, ...}, "methods": {"seam": {"requests", "ok",
//   "guidance_skipped", "mean_ms", "p50_ms", "p90_ms", "p99_ms", "max_ms"}, ...},
//   "server_mean_ms": {"queue", "preprocess", "prefix", "denoise", "guidance", "total"},
//   "client_overhead_ms", "client_overhead_percentiles_ms": {"p50", "p90", "p99"},
//   "warmup_requests", "warmup_errors",
//   "versions": {"12": {"requests", "ok", "errors", "requested", "status_codes": {...},
//                "mean_ms", "min_ms", "p50_ms", "p90_ms", "p95_ms", "p99_ms", "max_ms"}, ...}
//   (keys are decimal versions, ascending; "0" as in the contract), "version_mismatches",
//   "first_errors": {"INVALID_ARGUMENT": {"count", "message"}, ...} (warm-up included)}.
nlohmann::ordered_json LoadReportJson(const std::vector<LevelStats>& levels, const nlohmann::ordered_json& settings,
                                      const nlohmann::ordered_json& model, const MachineInfo& machine,
                                      const std::string& date);

// CSV with the header line of kCsvColumns and one row per level; status_codes and methods
// are "NAME=count" pairs joined by ';' (no commas, so no quoting).
std::string LevelsCsv(const std::vector<LevelStats>& levels);
extern const char* const kCsvColumns;

}  // namespace seam::load
