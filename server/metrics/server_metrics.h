// ServerMetrics: the SEAM server's metric set, as the one object the service holds.
//
// Contract
// - Families (all durations in seconds, Prometheus's base unit):
//     seam_requests_total{code, method, model, version}
//                                           counter, one per finished request
//     seam_queue_seconds{method, model, version}       histogram, wait in the worker queue
//     seam_preprocess_seconds{method, model, version}  histogram, observation preprocessing
//     seam_prefix_seconds{method, model, version}      histogram, vision-language prefix pass
//     seam_denoise_seconds{method, model, version}     histogram, the Euler loop (the paper's
//                                           D-Cost is the ratio of its means across methods)
//     seam_request_seconds{method, model, version}     histogram, whole request, server side
//     seam_model_version_state{model, version, state}  gauge, 1 for a served version's
//                                           current state and 0 for its other states
//     seam_active_sessions                  gauge
//     seam_batch_size                       histogram, requests per computed batch
//                                           (buckets 1, 2, 4, ..., 256)
//     seam_queue_depth                      gauge
//     seam_inflight_requests                gauge
//     seam_build_info{version, model}       gauge, always 1 (one series at a time)
//   plus SmoothnessTelemetry's seam_joins_total and seam_join_* families (by method only).
//   Labels render in the order listed. Latency buckets: a 1-2-5 series from 100 µs to 20 s,
//   then 30 s (about three per decade, log-spaced; LatencyBucketsSeconds()).
// - One request family, not two: requests by method alone is
//   sum by (method) (seam_requests_total), so a separate seam_requests_by_method_total
//   would only double the series and could disagree with it mid-scrape. Likewise per model
//   or per version: sum by (model) / sum by (model, version).
// - `method` is the requested method ("baseline", "seam", ...), counted once the request
//   finishes, whatever its code. `model` and `version` name the model version that answered
//   (the caller passes what the request resolved to, or what it asked for when it resolved
//   to nothing). Label values are bounded here, because every distinct combination is
//   kept for the life of the process (a counter per code plus five histograms of 21
//   samples each), and the values may come from clients:
//   * method and model: an empty value is recorded as "unknown", one that is not a token
//     of [A-Za-z0-9_.-] up to 64 bytes as "invalid", and once `max_methods` distinct
//     methods (`max_models` models) have been seen, any new one as "other". The reserved
//     values "unknown", "invalid" and "other", when asked for as such, are recorded as
//     themselves and do not count toward the cap.
//   * version: the decimal of a positive version; 0 or negative (none named, none
//     resolved) is "unknown". Each model label (its bounded value, "other" included) keeps
//     its first `max_versions_per_model` distinct versions; any later one is "other".
//   The caps count every value seen since start, not the ones served now: a request
//   series never disappears (counters must not go backwards), so a retired version keeps
//   its slot. A server that rolls through more than `max_versions_per_model` versions of
//   a model records the newer ones as "other" until it restarts; raise the cap for that.
//   At most (max_methods + 3) x (max_models + 3) x (max_versions_per_model + 2)
//   combinations can exist, though only those that happen are created.
//   A code name that is not one of gRPC's canonical upper-snake names is recorded as
//   "UNKNOWN".
// - RequestTimings are microseconds; a stage that did not run (e.g. the denoise stage of
//   a request refused in preprocessing) is RequestTimings::kNotRun and is not observed,
//   so failed requests do not drag the stage histograms toward zero. A negative value
//   other than kNotRun is treated the same way.
// - seam_model_version_state, kube-state-metrics style: a (model, version) the repository
//   reported has one series per state in {"loading", "ready", "failed", "unloading"}, the
//   current one 1 and the others 0, so `seam_model_version_state{state="ready"} == 1`
//   selects the ready versions and a version's series do not come and go as it changes
//   state. A transition zeroes the old state before it sets the new one, so a scrape in
//   between may see no state at 1 but never two. RemoveModelVersion deletes all four once
//   the version is gone. These labels come from the repository, not from clients (its
//   names are the same tokens), so they are not capped: they are bounded by the versions
//   served, which RemoveModelVersion keeps current. A model that is not such a token, a
//   version that is not positive, or a state not in the list is ignored (no series, no
//   log): the caller's bug must not become a series, and mapping it to "failed" would
//   raise an alert for a failure that did not happen.
// - Joins: RecordJoin as in smoothness_telemetry.h, with the method bounded as above (it
//   shares max_methods with the request families).
// - The metrics are prometheus-cpp's (metrics_registry.h); RenderPrometheusText is
//   prometheus::TextSerializer's output, ordered as metrics_registry.h says. Every value
//   observed here is finite (microseconds / 1e6, batch sizes, validated joins).
// Thread-safety: every method may be called concurrently from any thread. Counter and
// gauge updates are atomics; each histogram observation takes that histogram's own mutex
// (prometheus-cpp), five per request, each held for a few adds. Finding a request's series
// bounds its labels and looks the (method, model, version) series up under a shared lock;
// only a label value seen for the first time, or a new combination, takes the lock
// exclusively. A (code, series) pair's counter is resolved once, under the family's mutex,
// and then read through an atomic pointer. The state gauge's calls take their own mutex.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <shared_mutex>
#include <string>
#include <string_view>
#include <tuple>
#include <utility>
#include <vector>

#include "common/status.h"
#include "server/metrics/metrics_registry.h"
#include "server/metrics/smoothness_telemetry.h"

namespace seam {

// Server-side durations of one request, microseconds.
struct RequestTimings {
  static constexpr int64_t kNotRun = -1;
  int64_t queue_us = kNotRun;
  int64_t preprocess_us = kNotRun;
  int64_t prefix_us = kNotRun;
  int64_t denoise_us = kNotRun;
  int64_t total_us = kNotRun;
};

// 100 µs ... 30 s, see the contract above.
std::vector<double> LatencyBucketsSeconds();

struct ServerMetricsOptions {
  std::string version;  // empty: this build's project version (CMake's PROJECT_VERSION)
  std::string model;    // e.g. the bundle name; SetBuildInfo changes it once loaded
  std::vector<double> latency_buckets = LatencyBucketsSeconds();
  SmoothnessTelemetryOptions smoothness;
  int max_methods = 16;             // distinct method labels before new ones become "other"
  int max_models = 16;              // distinct model labels before new ones become "other"
  int max_versions_per_model = 16;  // distinct versions of one model label before "other"
};

class ServerMetrics {
 public:
  static Result<std::unique_ptr<ServerMetrics>> Create(ServerMetricsOptions options = {});
  ServerMetrics(const ServerMetrics&) = delete;
  ServerMetrics& operator=(const ServerMetrics&) = delete;

  // One finished request. `code_name` as gRPC spells it: "OK", "INVALID_ARGUMENT", ...
  // `model` and `version` name the model version that answered; empty / 0 (the defaults)
  // record "unknown". All labels are bounded as the contract says.
  void RecordRequest(std::string_view code_name, std::string_view method, const RequestTimings& timings,
                     std::string_view model = {}, int64_t version = 0);
  // The same with a seam::StatusCode (which mirrors gRPC's codes one-to-one).
  void RecordRequest(StatusCode code, std::string_view method, const RequestTimings& timings,
                     std::string_view model = {}, int64_t version = 0);

  // seam_model_version_state: `state` ("loading", "ready", "failed" or "unloading")
  // becomes the version's one state at 1, its other states 0. Anything else is ignored,
  // as the contract says.
  void SetModelVersionState(std::string_view model, int64_t version, std::string_view state);
  // Removes the version's state series (once it has been unloaded); its request series
  // stay. A version with no state series is a no-op.
  void RemoveModelVersion(std::string_view model, int64_t version);

  // One finished Infer request as its transport saw it: seam_protocol_requests_total
  // {protocol, code}. Protocols: "grpc", "openpi", "local"; any other is "other".
  void RecordProtocolRequest(std::string_view protocol, StatusCode code);
  void SetOpenpiConnections(int connections);

  void SetActiveSessions(int sessions);
  void SetQueueDepth(int depth);
  // One batch handed to the engine, of `rows` requests (ignored when not positive).
  void RecordBatch(int rows);

  // Counts one in-flight request from construction until destruction (movable, so it can
  // travel with a callback-API reactor).
  class InflightRequest {
   public:
    InflightRequest() = default;
    explicit InflightRequest(prometheus::Gauge* gauge);
    InflightRequest(InflightRequest&& other) noexcept;
    InflightRequest& operator=(InflightRequest&& other) noexcept;
    InflightRequest(const InflightRequest&) = delete;
    InflightRequest& operator=(const InflightRequest&) = delete;
    ~InflightRequest();
    void Finish();  // ends the count early; idempotent

   private:
    prometheus::Gauge* gauge_ = nullptr;
  };
  [[nodiscard]] InflightRequest TrackInflight();

  // Replaces the build_info series (e.g. once the model has loaded). An empty version
  // keeps the current one.
  void SetBuildInfo(std::string_view version, std::string_view model);

  // Records one chunk join (see SmoothnessTelemetry::RecordJoin); returns its numbers.
  Result<JoinSample> RecordJoin(std::string_view method, const float* previous_last, const float* new_head, int dim);

  const SmoothnessTelemetry& smoothness() const { return *smoothness_; }
  // For families the service adds of its own; they render with the rest.
  MetricsRegistry& registry() { return registry_; }

  // What GET /metrics serves: pass [&m] { return m.RenderPrometheusText(); } to
  // MetricsHttpServer.
  std::string RenderPrometheusText() const { return registry_.RenderPrometheusText(); }

 private:
  static constexpr size_t kCodes = static_cast<size_t>(StatusCode::kUnauthenticated) + 1;

  // The series of one (method, model, version) label set, resolved once so a request does
  // one lookup.
  struct RequestSeries {
    std::string method;  // the bounded labels, as rendered
    std::string model;
    std::string version;
    prometheus::Histogram* queue = nullptr;
    prometheus::Histogram* preprocess = nullptr;
    prometheus::Histogram* prefix = nullptr;
    prometheus::Histogram* denoise = nullptr;
    prometheus::Histogram* request = nullptr;
    // seam_requests_total{code, method, model, version} by code, created when a code is
    // first seen (so only codes that happened render); null until then.
    std::array<std::atomic<prometheus::Counter*>, kCodes> requests{};
  };

  using NameSet = std::set<std::string, std::less<>>;
  // A bounded label set: method, model, and the version (a positive version, or
  // kUnknownVersion / kOtherVersion). Views into labels_mu_'s sets or string constants.
  using LabelKey = std::tuple<std::string_view, std::string_view, int64_t>;
  using SeriesKey = std::tuple<std::string, std::string, int64_t>;
  static constexpr int64_t kUnknownVersion = 0;
  static constexpr int64_t kOtherVersion = -1;

  explicit ServerMetrics(const ServerMetricsOptions& options)
      : max_methods_(static_cast<size_t>(options.max_methods)),
        max_models_(static_cast<size_t>(options.max_models)),
        max_versions_per_model_(static_cast<size_t>(options.max_versions_per_model)) {}
  // The series for a request's labels, bounded as the contract says.
  RequestSeries& SeriesFor(std::string_view method, std::string_view model, int64_t version);
  // The bounded labels. With `admit` false (labels_mu_ held shared) nothing changes, and
  // nullopt means some value would be counted toward its cap now: ask again with `admit`
  // true, holding labels_mu_ exclusively.
  std::optional<LabelKey> BoundLabels(std::string_view method, std::string_view model, int64_t version, bool admit);
  // The bounded method label alone (for joins).
  std::string MethodLabel(std::string_view method);
  // seam_requests_total{code, method, model, version}; null only if prometheus-cpp failed
  // to create it.
  prometheus::Counter* RequestCounter(RequestSeries& series, StatusCode code);

  static constexpr std::array<std::string_view, 3> kProtocols = {"grpc", "openpi", "local"};

  MetricsRegistry registry_;
  CounterFamily* requests_ = nullptr;
  CounterFamily* protocol_requests_ = nullptr;
  // seam_protocol_requests_total children by [protocol (kProtocols, then "other")][code].
  std::array<std::array<std::atomic<prometheus::Counter*>, kCodes>, kProtocols.size() + 1> protocol_counters_{};
  prometheus::Gauge* openpi_connections_ = nullptr;
  HistogramFamily* queue_seconds_ = nullptr;
  HistogramFamily* preprocess_seconds_ = nullptr;
  HistogramFamily* prefix_seconds_ = nullptr;
  HistogramFamily* denoise_seconds_ = nullptr;
  HistogramFamily* request_seconds_ = nullptr;
  prometheus::Gauge* active_sessions_ = nullptr;
  prometheus::Gauge* queue_depth_ = nullptr;
  prometheus::Histogram* batch_size_ = nullptr;
  prometheus::Gauge* inflight_ = nullptr;
  GaugeFamily* build_info_ = nullptr;
  GaugeFamily* model_version_state_ = nullptr;
  std::unique_ptr<SmoothnessTelemetry> smoothness_;

  const size_t max_methods_;
  const size_t max_models_;
  const size_t max_versions_per_model_;
  std::shared_mutex labels_mu_;
  NameSet methods_;  // guarded by labels_mu_: methods counted toward max_methods
  NameSet models_;   // guarded by labels_mu_: models counted toward max_models
  // guarded by labels_mu_: by bounded model label, its versions counted toward
  // max_versions_per_model
  std::map<std::string, std::set<int64_t>, std::less<>> versions_;
  // Pointers, so a series stays at one address as the map grows.
  std::map<SeriesKey, std::unique_ptr<RequestSeries>, std::less<>> series_;  // guarded by labels_mu_

  // The states seam_model_version_state knows, in the order of a version's gauges.
  static constexpr std::array<std::string_view, 4> kStates = {"loading", "ready", "failed", "unloading"};
  std::mutex state_mu_;
  // guarded by state_mu_: a (model, version)'s gauges, one per kStates entry
  std::map<std::pair<std::string, int64_t>, std::array<prometheus::Gauge*, kStates.size()>> states_;

  std::mutex build_mu_;
  std::string build_version_;                       // guarded by build_mu_
  std::string build_model_;                         // guarded by build_mu_
  prometheus::Gauge* build_info_series_ = nullptr;  // guarded by build_mu_; the one rendered series
};

}  // namespace seam
