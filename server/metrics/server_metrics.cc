#include "server/metrics/server_metrics.h"

#include <utility>

#ifndef SEAM_SERVER_VERSION
#define SEAM_SERVER_VERSION "unknown"
#endif

namespace seam {
namespace {

constexpr size_t kMaxMethodLength = 64;

bool IsMethodToken(std::string_view method) {
  if (method.empty() || method.size() > kMaxMethodLength) return false;
  for (const char c : method) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

// gRPC's canonical names; anything else would be an unbounded label value.
StatusCode BoundedCode(std::string_view code_name) {
  for (int code = 0; code <= static_cast<int>(StatusCode::kUnauthenticated); ++code) {
    if (StatusCodeName(static_cast<StatusCode>(code)) == code_name) return static_cast<StatusCode>(code);
  }
  return StatusCode::kUnknown;
}

void ObserveMicros(prometheus::Histogram* histogram, int64_t micros) {
  if (histogram == nullptr || micros < 0) return;  // kNotRun, or nonsense that must not skew the buckets
  // Dividing (not multiplying by 1e-6) gives the double nearest the exact quotient, so
  // e.g. 250 µs lands exactly on the 0.00025 bound's side Prometheus expects.
  histogram->Observe(static_cast<double>(micros) / 1e6);
}

}  // namespace

std::vector<double> LatencyBucketsSeconds() {
  return {0.0001, 0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05,
          0.1,    0.2,    0.5,    1.0,   2.0,   5.0,   10.0, 20.0, 30.0};
}

Result<std::unique_ptr<ServerMetrics>> ServerMetrics::Create(ServerMetricsOptions options) {
  if (options.max_methods < 1) {
    return InvalidArgumentError("server metrics: max_methods must be at least 1, got " +
                                std::to_string(options.max_methods));
  }
  std::unique_ptr<ServerMetrics> m(new ServerMetrics(options.max_methods));
  MetricsRegistry& r = m->registry_;
  const std::vector<std::string> by_method = {"method"};
  const std::vector<double>& buckets = options.latency_buckets;

  SEAM_ASSIGN_OR_RETURN(m->requests_,
                        r.AddCounter("seam_requests_total",
                                     "Finished requests by gRPC status code and requested "
                                     "method.",
                                     {"code", "method"}));
  SEAM_ASSIGN_OR_RETURN(
      m->queue_seconds_,
      r.AddHistogram("seam_queue_seconds", "Time a request waited in the worker queue.", by_method,
                     buckets));
  SEAM_ASSIGN_OR_RETURN(
      m->preprocess_seconds_,
      r.AddHistogram("seam_preprocess_seconds", "Time spent preprocessing the observation.",
                     by_method, buckets));
  SEAM_ASSIGN_OR_RETURN(
      m->prefix_seconds_,
      r.AddHistogram("seam_prefix_seconds", "Time of the vision-language prefix pass.", by_method,
                     buckets));
  SEAM_ASSIGN_OR_RETURN(
      m->denoise_seconds_,
      r.AddHistogram("seam_denoise_seconds", "Time of the action expert's denoising loop.",
                     by_method, buckets));
  SEAM_ASSIGN_OR_RETURN(m->request_seconds_,
                        r.AddHistogram("seam_request_seconds", "Whole request time on the server.",
                                       by_method, buckets));

  HistogramFamily* batch_family = nullptr;
  SEAM_ASSIGN_OR_RETURN(batch_family,
                        r.AddHistogram("seam_batch_size", "Requests computed together in one batch.", {},
                                       {1, 2, 4, 8, 16, 32, 64, 128, 256}));
  SEAM_ASSIGN_OR_RETURN(m->batch_size_, batch_family->WithLabels({}));

  SEAM_ASSIGN_OR_RETURN(m->protocol_requests_,
                        r.AddCounter("seam_protocol_requests_total",
                                     "Finished Infer requests by the protocol that carried them (grpc, "
                                     "openpi) and status code, refusals before validation included.",
                                     {"protocol", "code"}));

  GaugeFamily* family = nullptr;
  SEAM_ASSIGN_OR_RETURN(family, r.AddGauge("seam_active_sessions", "Open robot sessions."));
  SEAM_ASSIGN_OR_RETURN(m->active_sessions_, family->WithLabels({}));
  SEAM_ASSIGN_OR_RETURN(family, r.AddGauge("seam_openpi_connections", "Open openpi WebSocket connections."));
  SEAM_ASSIGN_OR_RETURN(m->openpi_connections_, family->WithLabels({}));
  SEAM_ASSIGN_OR_RETURN(family,
                        r.AddGauge("seam_queue_depth", "Requests waiting in the worker queue."));
  SEAM_ASSIGN_OR_RETURN(m->queue_depth_, family->WithLabels({}));
  SEAM_ASSIGN_OR_RETURN(
      family, r.AddGauge("seam_inflight_requests", "Requests received and not yet answered."));
  SEAM_ASSIGN_OR_RETURN(m->inflight_, family->WithLabels({}));
  SEAM_ASSIGN_OR_RETURN(m->build_info_,
                        r.AddGauge("seam_build_info",
                                   "Always 1; the labels name the server version and the "
                                   "loaded model.",
                                   {"version", "model"}));

  SEAM_ASSIGN_OR_RETURN(m->smoothness_, SmoothnessTelemetry::Create(&r, options.smoothness));

  m->SetBuildInfo(options.version.empty() ? std::string_view(SEAM_SERVER_VERSION)
                                          : std::string_view(options.version),
                  options.model);
  return m;
}

ServerMetrics::MethodSeries& ServerMetrics::SeriesForLabel(const std::string& label, bool counts_toward_cap) {
  {
    std::shared_lock<std::shared_mutex> lock(methods_mu_);
    const auto it = methods_.find(label);
    if (it != methods_.end()) return *it->second;
  }
  std::unique_lock<std::shared_mutex> lock(methods_mu_);
  const auto it = methods_.find(label);
  if (it != methods_.end()) return *it->second;
  std::string bounded = label;
  if (counts_toward_cap) {
    if (capped_methods_ >= max_methods_) {
      bounded = "other";
      const auto other = methods_.find(bounded);
      if (other != methods_.end()) return *other->second;
    } else {
      ++capped_methods_;
    }
  }
  // One label value per family, as declared, so WithLabels fails only if prometheus-cpp
  // cannot allocate; a null histogram is then skipped by ObserveMicros.
  const auto child = [&bounded](HistogramFamily* family) -> prometheus::Histogram* {
    Result<prometheus::Histogram*> histogram = family->WithLabels({bounded});
    return histogram.ok() ? histogram.value() : nullptr;
  };
  auto series = std::make_unique<MethodSeries>();
  series->label = bounded;
  series->queue = child(queue_seconds_);
  series->preprocess = child(preprocess_seconds_);
  series->prefix = child(prefix_seconds_);
  series->denoise = child(denoise_seconds_);
  series->request = child(request_seconds_);
  return *methods_.emplace(bounded, std::move(series)).first->second;
}

prometheus::Counter* ServerMetrics::RequestCounter(MethodSeries& series, StatusCode code) {
  std::atomic<prometheus::Counter*>& slot = series.requests[static_cast<size_t>(code)];
  prometheus::Counter* counter = slot.load(std::memory_order_acquire);
  if (counter != nullptr) return counter;
  // Racing first requests both get the family's one child for these labels.
  Result<prometheus::Counter*> created = requests_->WithLabels({StatusCodeName(code), series.label});
  if (!created.ok()) return nullptr;
  slot.store(created.value(), std::memory_order_release);
  return created.value();
}

ServerMetrics::MethodSeries& ServerMetrics::SeriesFor(std::string_view method) {
  if (method.empty()) return SeriesForLabel("unknown", /*counts_toward_cap=*/false);
  if (!IsMethodToken(method)) return SeriesForLabel("invalid", /*counts_toward_cap=*/false);
  return SeriesForLabel(std::string(method), /*counts_toward_cap=*/true);
}

void ServerMetrics::RecordRequest(std::string_view code_name, std::string_view method,
                                  const RequestTimings& timings) {
  RecordRequest(BoundedCode(code_name), method, timings);
}

void ServerMetrics::RecordRequest(StatusCode code, std::string_view method, const RequestTimings& timings) {
  // The service's path: the code is used as it is, not printed and looked up again.
  const int value = static_cast<int>(code);
  if (value < 0 || value > static_cast<int>(StatusCode::kUnauthenticated)) code = StatusCode::kUnknown;
  MethodSeries& series = SeriesFor(method);
  prometheus::Counter* requests = RequestCounter(series, code);
  if (requests != nullptr) requests->Increment();
  ObserveMicros(series.queue, timings.queue_us);
  ObserveMicros(series.preprocess, timings.preprocess_us);
  ObserveMicros(series.prefix, timings.prefix_us);
  ObserveMicros(series.denoise, timings.denoise_us);
  ObserveMicros(series.request, timings.total_us);
}

void ServerMetrics::RecordProtocolRequest(std::string_view protocol, StatusCode code) {
  const int value = static_cast<int>(code);
  if (value < 0 || value > static_cast<int>(StatusCode::kUnauthenticated)) code = StatusCode::kUnknown;
  // A closed set of labels: a transport this build does not know counts as "other".
  size_t row = 0;
  while (row < kProtocols.size() && kProtocols[row] != protocol) ++row;
  std::atomic<prometheus::Counter*>& slot = protocol_counters_[row][static_cast<size_t>(code)];
  prometheus::Counter* counter = slot.load(std::memory_order_acquire);
  if (counter == nullptr) {
    Result<prometheus::Counter*> created = protocol_requests_->WithLabels(
        {row < kProtocols.size() ? std::string(kProtocols[row]) : std::string("other"), StatusCodeName(code)});
    if (!created.ok()) return;
    counter = created.value();
    slot.store(counter, std::memory_order_release);
  }
  counter->Increment();
}

void ServerMetrics::SetOpenpiConnections(int connections) {
  openpi_connections_->Set(static_cast<double>(connections));
}

void ServerMetrics::SetActiveSessions(int sessions) {
  active_sessions_->Set(static_cast<double>(sessions));
}

void ServerMetrics::SetQueueDepth(int depth) { queue_depth_->Set(static_cast<double>(depth)); }

void ServerMetrics::RecordBatch(int rows) {
  if (rows > 0) batch_size_->Observe(static_cast<double>(rows));
}

ServerMetrics::InflightRequest::InflightRequest(prometheus::Gauge* gauge) : gauge_(gauge) {
  if (gauge_ != nullptr) gauge_->Increment();
}

ServerMetrics::InflightRequest::InflightRequest(InflightRequest&& other) noexcept
    : gauge_(std::exchange(other.gauge_, nullptr)) {}

ServerMetrics::InflightRequest& ServerMetrics::InflightRequest::operator=(
    InflightRequest&& other) noexcept {
  if (this != &other) {
    Finish();
    gauge_ = std::exchange(other.gauge_, nullptr);
  }
  return *this;
}

ServerMetrics::InflightRequest::~InflightRequest() { Finish(); }

void ServerMetrics::InflightRequest::Finish() {
  if (gauge_ != nullptr) gauge_->Decrement();
  gauge_ = nullptr;
}

ServerMetrics::InflightRequest ServerMetrics::TrackInflight() { return InflightRequest(inflight_); }

void ServerMetrics::SetBuildInfo(std::string_view version, std::string_view model) {
  std::lock_guard<std::mutex> lock(build_mu_);
  std::string new_version = version.empty() ? build_version_ : std::string(version);
  // Drop the old series first so a scrape never shows two build_info lines at 1.
  if (build_info_series_ != nullptr) build_info_->Remove(build_info_series_);
  build_version_ = std::move(new_version);
  build_model_ = std::string(model);
  Result<prometheus::Gauge*> gauge = build_info_->WithLabels({build_version_, build_model_});
  build_info_series_ = gauge.ok() ? gauge.value() : nullptr;
  if (build_info_series_ != nullptr) build_info_series_->Set(1.0);
}

Result<JoinSample> ServerMetrics::RecordJoin(std::string_view method, const float* previous_last,
                                             const float* new_head, int dim) {
  return smoothness_->RecordJoin(SeriesFor(method).label, previous_last, new_head, dim);
}

}  // namespace seam
