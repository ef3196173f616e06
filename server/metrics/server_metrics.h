// ServerMetrics: the SEAM server's metric set, as the one object the service holds.
//
// Contract
// - Families (all durations in seconds, Prometheus's base unit):
//     seam_requests_total{code, method}     counter, one per finished request
//     seam_queue_seconds{method}            histogram, wait in the worker queue
//     seam_preprocess_seconds{method}       histogram, observation preprocessing
//     seam_prefix_seconds{method}           histogram, vision-language prefix pass
//     seam_denoise_seconds{method}          histogram, the Euler loop (the paper's D-Cost
//                                           is the ratio of its means across methods)
//     seam_request_seconds{method}          histogram, whole request, server side
//     seam_active_sessions                  gauge
//     seam_batch_size                       histogram, requests per computed batch
//                                           (buckets 1, 2, 4, ..., 256)
//     seam_queue_depth                      gauge
//     seam_inflight_requests                gauge
//     seam_build_info{version, model}       gauge, always 1 (one series at a time)
//   plus SmoothnessTelemetry's seam_joins_total and seam_join_* families.
//   Latency buckets: a 1-2-5 series from 100 µs to 20 s, then 30 s (about three per
//   decade, log-spaced; LatencyBucketsSeconds()).
// - One request family, not two: requests by method alone is
//   sum by (method) (seam_requests_total), so a separate seam_requests_by_method_total
//   would only double the series and could disagree with it mid-scrape.
// - `method` is the requested method ("baseline", "seam", ...), counted once the request
//   finishes, whatever its code. Label values are bounded here, because they may come
//   from clients: an empty method is recorded as "unknown", one that is not a token of
//   [A-Za-z0-9_.-] up to 64 bytes as "invalid", and once `max_methods` distinct methods
//   have been seen any new one as "other". A code name that is not one of gRPC's
//   canonical upper-snake names is recorded as "UNKNOWN".
// - RequestTimings are microseconds; a stage that did not run (e.g. the denoise stage of
//   a request refused in preprocessing) is RequestTimings::kNotRun and is not observed,
//   so failed requests do not drag the stage histograms toward zero. A negative value
//   other than kNotRun is treated the same way.
// - Joins: RecordJoin as in smoothness_telemetry.h, with the method bounded as above.
// - The metrics are prometheus-cpp's (metrics_registry.h); RenderPrometheusText is
//   prometheus::TextSerializer's output, ordered as metrics_registry.h says. Every value
//   observed here is finite (microseconds / 1e6, batch sizes, validated joins).
// Thread-safety: every method may be called concurrently from any thread. Counter and
// gauge updates are atomics; each histogram observation takes that histogram's own mutex
// (prometheus-cpp), five per request, each held for a few adds. Finding a method's series
// takes a shared lock; a (code, method) pair's counter is resolved once, under the
// family's mutex, and then read through an atomic pointer.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <string>
#include <string_view>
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
  int max_methods = 16;  // distinct method labels before new ones become "other"
};

class ServerMetrics {
 public:
  static Result<std::unique_ptr<ServerMetrics>> Create(ServerMetricsOptions options = {});
  ServerMetrics(const ServerMetrics&) = delete;
  ServerMetrics& operator=(const ServerMetrics&) = delete;

  // One finished request. `code_name` as gRPC spells it: "OK", "INVALID_ARGUMENT", ...
  void RecordRequest(std::string_view code_name, std::string_view method,
                     const RequestTimings& timings);
  // The same with a seam::StatusCode (which mirrors gRPC's codes one-to-one).
  void RecordRequest(StatusCode code, std::string_view method, const RequestTimings& timings);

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
  Result<JoinSample> RecordJoin(std::string_view method, const float* previous_last,
                                const float* new_head, int dim);

  const SmoothnessTelemetry& smoothness() const { return *smoothness_; }
  // For families the service adds of its own; they render with the rest.
  MetricsRegistry& registry() { return registry_; }

  // What GET /metrics serves: pass [&m] { return m.RenderPrometheusText(); } to
  // MetricsHttpServer.
  std::string RenderPrometheusText() const { return registry_.RenderPrometheusText(); }

 private:
  static constexpr size_t kCodes = static_cast<size_t>(StatusCode::kUnauthenticated) + 1;

  // The series of one method label, resolved once so a request does one lookup.
  struct MethodSeries {
    std::string label;
    prometheus::Histogram* queue = nullptr;
    prometheus::Histogram* preprocess = nullptr;
    prometheus::Histogram* prefix = nullptr;
    prometheus::Histogram* denoise = nullptr;
    prometheus::Histogram* request = nullptr;
    // seam_requests_total{code, method=label} by code, created when a code is first seen
    // (so only codes that happened render); null until then.
    std::array<std::atomic<prometheus::Counter*>, kCodes> requests{};
  };

  explicit ServerMetrics(int max_methods) : max_methods_(max_methods) {}
  // The series for a requested method, its label bounded as the contract says.
  MethodSeries& SeriesFor(std::string_view method);
  MethodSeries& SeriesForLabel(const std::string& label, bool counts_toward_cap);
  // seam_requests_total{code, method}; null only if prometheus-cpp failed to create it.
  prometheus::Counter* RequestCounter(MethodSeries& series, StatusCode code);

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
  std::unique_ptr<SmoothnessTelemetry> smoothness_;

  const int max_methods_;
  std::shared_mutex methods_mu_;
  // Pointers, so a series stays at one address as the map grows.
  std::map<std::string, std::unique_ptr<MethodSeries>, std::less<>> methods_;  // guarded by methods_mu_
  int capped_methods_ = 0;  // guarded by methods_mu_: methods counted toward max_methods

  std::mutex build_mu_;
  std::string build_version_;                       // guarded by build_mu_
  std::string build_model_;                         // guarded by build_mu_
  prometheus::Gauge* build_info_series_ = nullptr;  // guarded by build_mu_; the one rendered series
};

}  // namespace seam
