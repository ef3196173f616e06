#include "server/metrics/server_metrics.h"

#include <algorithm>
#include <utility>

#ifndef SEAM_SERVER_VERSION
#define SEAM_SERVER_VERSION "unknown"
#endif

namespace seam {
namespace {

constexpr size_t kMaxNameLength = 64;

// Label values with a meaning of their own; see the header's contract.
constexpr std::string_view kUnknown = "unknown";
constexpr std::string_view kInvalid = "invalid";
constexpr std::string_view kOther = "other";

bool IsNameToken(std::string_view name) {
  if (name.empty() || name.size() > kMaxNameLength) return false;
  for (const char c : name) {
    const bool ok =
        (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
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

// The label for a requested method or model name. `admitted` holds the names counted
// toward `cap`; a new name is added to it only when `admit` is true, and otherwise the
// answer is nullopt (the caller asks again with admit, under its exclusive lock). The view
// points into `admitted` or at a constant, so it lives as long as the set's entry.
std::optional<std::string_view> BoundName(std::string_view name, std::set<std::string, std::less<>>* admitted,
                                          size_t cap, bool admit) {
  if (name.empty()) return kUnknown;
  if (!IsNameToken(name)) return kInvalid;
  for (const std::string_view reserved : {kUnknown, kInvalid, kOther}) {
    if (name == reserved) return reserved;
  }
  const auto it = admitted->find(name);
  if (it != admitted->end()) return std::string_view(*it);
  if (admitted->size() >= cap) return kOther;
  if (!admit) return std::nullopt;
  return std::string_view(*admitted->emplace(name).first);
}

// The version the label stands for, bounded like BoundName; `admitted` is null when the
// model has no versions yet.
std::optional<int64_t> BoundVersion(int64_t version, std::set<int64_t>* admitted, size_t cap, bool admit,
                                    int64_t unknown, int64_t other) {
  if (version <= 0) return unknown;
  if (admitted != nullptr && admitted->count(version) > 0) return version;
  if (admitted != nullptr && admitted->size() >= cap) return other;
  if (!admit || admitted == nullptr) return std::nullopt;
  admitted->insert(version);
  return version;
}

}  // namespace

std::vector<double> LatencyBucketsSeconds() {
  return {0.0001, 0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05,
          0.1,    0.2,    0.5,    1.0,   2.0,   5.0,   10.0, 20.0, 30.0};
}

Result<std::unique_ptr<ServerMetrics>> ServerMetrics::Create(ServerMetricsOptions options) {
  for (const auto& [name, cap] : {std::pair<const char*, int>{"max_methods", options.max_methods},
                                  {"max_models", options.max_models},
                                  {"max_versions_per_model", options.max_versions_per_model}}) {
    if (cap < 1) {
      return InvalidArgumentError(std::string("server metrics: ") + name + " must be at least 1, got " +
                                  std::to_string(cap));
    }
  }
  std::unique_ptr<ServerMetrics> m(new ServerMetrics(options));
  MetricsRegistry& r = m->registry_;
  const std::vector<std::string> by_request = {"method", "model", "version"};
  const std::vector<double>& buckets = options.latency_buckets;

  SEAM_ASSIGN_OR_RETURN(m->requests_, r.AddCounter("seam_requests_total",
                                                   "Finished requests by gRPC status code, requested method, and the "
                                                   "model and version that answered.",
                                                   {"code", "method", "model", "version"}));
  SEAM_ASSIGN_OR_RETURN(
      m->queue_seconds_,
      r.AddHistogram("seam_queue_seconds", "Time a request waited in the worker queue.", by_request, buckets));
  SEAM_ASSIGN_OR_RETURN(
      m->preprocess_seconds_,
      r.AddHistogram("seam_preprocess_seconds", "Time spent preprocessing the observation.", by_request, buckets));
  SEAM_ASSIGN_OR_RETURN(
      m->prefix_seconds_,
      r.AddHistogram("seam_prefix_seconds", "Time of the vision-language prefix pass.", by_request, buckets));
  SEAM_ASSIGN_OR_RETURN(
      m->denoise_seconds_,
      r.AddHistogram("seam_denoise_seconds", "Time of the action expert's denoising loop.", by_request, buckets));
  SEAM_ASSIGN_OR_RETURN(m->request_seconds_, r.AddHistogram("seam_request_seconds", "Whole request time on the server.",
                                                            by_request, buckets));

  HistogramFamily* batch_family = nullptr;
  SEAM_ASSIGN_OR_RETURN(batch_family, r.AddHistogram("seam_batch_size", "Requests computed together in one batch.", {},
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
  SEAM_ASSIGN_OR_RETURN(family, r.AddGauge("seam_queue_depth", "Requests waiting in the worker queue."));
  SEAM_ASSIGN_OR_RETURN(m->queue_depth_, family->WithLabels({}));
  SEAM_ASSIGN_OR_RETURN(family, r.AddGauge("seam_inflight_requests", "Requests received and not yet answered."));
  SEAM_ASSIGN_OR_RETURN(m->inflight_, family->WithLabels({}));
  SEAM_ASSIGN_OR_RETURN(m->build_info_, r.AddGauge("seam_build_info",
                                                   "Always 1; the labels name the server version and the "
                                                   "loaded model.",
                                                   {"version", "model"}));
  SEAM_ASSIGN_OR_RETURN(m->model_version_state_,
                        r.AddGauge("seam_model_version_state",
                                   "1 for the current state of a model version (loading, ready, failed, "
                                   "unloading), 0 for its other states.",
                                   {"model", "version", "state"}));

  SEAM_ASSIGN_OR_RETURN(m->smoothness_, SmoothnessTelemetry::Create(&r, options.smoothness));

  m->SetBuildInfo(options.version.empty() ? std::string_view(SEAM_SERVER_VERSION) : std::string_view(options.version),
                  options.model);
  return m;
}

std::optional<ServerMetrics::LabelKey> ServerMetrics::BoundLabels(std::string_view method, std::string_view model,
                                                                  int64_t version, bool admit) {
  const std::optional<std::string_view> method_label = BoundName(method, &methods_, max_methods_, admit);
  const std::optional<std::string_view> model_label = BoundName(model, &models_, max_models_, admit);
  if (!method_label || !model_label) return std::nullopt;
  // Versions are counted per bounded model label, so "other" models share one allowance.
  std::set<int64_t>* versions = nullptr;
  if (admit && version > 0) {
    versions = &versions_.try_emplace(std::string(*model_label)).first->second;
  } else {
    const auto it = versions_.find(*model_label);
    if (it != versions_.end()) versions = &it->second;
  }
  const std::optional<int64_t> version_key =
      BoundVersion(version, versions, max_versions_per_model_, admit, kUnknownVersion, kOtherVersion);
  if (!version_key) return std::nullopt;
  return LabelKey{*method_label, *model_label, *version_key};
}

ServerMetrics::RequestSeries& ServerMetrics::SeriesFor(std::string_view method, std::string_view model,
                                                       int64_t version) {
  {
    std::shared_lock<std::shared_mutex> lock(labels_mu_);
    const std::optional<LabelKey> key = BoundLabels(method, model, version, /*admit=*/false);
    if (key) {
      const auto it = series_.find(*key);
      if (it != series_.end()) return *it->second;
    }
  }
  std::unique_lock<std::shared_mutex> lock(labels_mu_);
  // With admit, every label has a value (a full cap gives "other").
  const LabelKey key = *BoundLabels(method, model, version, /*admit=*/true);
  const auto it = series_.find(key);
  if (it != series_.end()) return *it->second;
  auto series = std::make_unique<RequestSeries>();
  series->method = std::string(std::get<0>(key));
  series->model = std::string(std::get<1>(key));
  const int64_t version_key = std::get<2>(key);
  series->version = version_key == kUnknownVersion ? std::string(kUnknown)
                    : version_key == kOtherVersion ? std::string(kOther)
                                                   : std::to_string(version_key);
  // One value per declared label, so WithLabels fails only if prometheus-cpp cannot
  // allocate; a null histogram is then skipped by ObserveMicros.
  const auto child = [&series](HistogramFamily* family) -> prometheus::Histogram* {
    Result<prometheus::Histogram*> histogram = family->WithLabels({series->method, series->model, series->version});
    return histogram.ok() ? histogram.value() : nullptr;
  };
  series->queue = child(queue_seconds_);
  series->preprocess = child(preprocess_seconds_);
  series->prefix = child(prefix_seconds_);
  series->denoise = child(denoise_seconds_);
  series->request = child(request_seconds_);
  SeriesKey owned{series->method, series->model, version_key};
  return *series_.emplace(std::move(owned), std::move(series)).first->second;
}

std::string ServerMetrics::MethodLabel(std::string_view method) {
  {
    std::shared_lock<std::shared_mutex> lock(labels_mu_);
    const std::optional<std::string_view> label = BoundName(method, &methods_, max_methods_, /*admit=*/false);
    if (label) return std::string(*label);
  }
  std::unique_lock<std::shared_mutex> lock(labels_mu_);
  return std::string(*BoundName(method, &methods_, max_methods_, /*admit=*/true));
}

prometheus::Counter* ServerMetrics::RequestCounter(RequestSeries& series, StatusCode code) {
  std::atomic<prometheus::Counter*>& slot = series.requests[static_cast<size_t>(code)];
  prometheus::Counter* counter = slot.load(std::memory_order_acquire);
  if (counter != nullptr) return counter;
  // Racing first requests both get the family's one child for these labels.
  Result<prometheus::Counter*> created =
      requests_->WithLabels({StatusCodeName(code), series.method, series.model, series.version});
  if (!created.ok()) return nullptr;
  slot.store(created.value(), std::memory_order_release);
  return created.value();
}

void ServerMetrics::RecordRequest(std::string_view code_name, std::string_view method, const RequestTimings& timings,
                                  std::string_view model, int64_t version) {
  RecordRequest(BoundedCode(code_name), method, timings, model, version);
}

void ServerMetrics::RecordRequest(StatusCode code, std::string_view method, const RequestTimings& timings,
                                  std::string_view model, int64_t version) {
  // The service's path: the code is used as it is, not printed and looked up again.
  const int value = static_cast<int>(code);
  if (value < 0 || value > static_cast<int>(StatusCode::kUnauthenticated)) code = StatusCode::kUnknown;
  RequestSeries& series = SeriesFor(method, model, version);
  prometheus::Counter* requests = RequestCounter(series, code);
  if (requests != nullptr) requests->Increment();
  ObserveMicros(series.queue, timings.queue_us);
  ObserveMicros(series.preprocess, timings.preprocess_us);
  ObserveMicros(series.prefix, timings.prefix_us);
  ObserveMicros(series.denoise, timings.denoise_us);
  ObserveMicros(series.request, timings.total_us);
}

void ServerMetrics::SetModelVersionState(std::string_view model, int64_t version, std::string_view state) {
  const auto current = std::find(kStates.begin(), kStates.end(), state);
  if (current == kStates.end() || !IsNameToken(model) || version <= 0) return;  // see the contract
  const std::string version_label = std::to_string(version);
  std::lock_guard<std::mutex> lock(state_mu_);
  const auto [it, inserted] = states_.try_emplace({std::string(model), version});
  std::array<prometheus::Gauge*, kStates.size()>& gauges = it->second;
  if (inserted) {
    for (size_t i = 0; i < kStates.size(); ++i) {
      Result<prometheus::Gauge*> gauge = model_version_state_->WithLabels({model, version_label, kStates[i]});
      gauges[i] = gauge.ok() ? gauge.value() : nullptr;  // null only if prometheus-cpp cannot allocate
    }
  }
  const size_t index = static_cast<size_t>(current - kStates.begin());
  // Zero the others first: a scrape in between sees no state at 1 rather than two.
  for (size_t i = 0; i < kStates.size(); ++i) {
    if (i != index && gauges[i] != nullptr) gauges[i]->Set(0.0);
  }
  if (gauges[index] != nullptr) gauges[index]->Set(1.0);
}

void ServerMetrics::RemoveModelVersion(std::string_view model, int64_t version) {
  std::lock_guard<std::mutex> lock(state_mu_);
  const auto it = states_.find({std::string(model), version});
  if (it == states_.end()) return;
  for (prometheus::Gauge* gauge : it->second) {
    if (gauge != nullptr) model_version_state_->Remove(gauge);
  }
  states_.erase(it);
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

void ServerMetrics::SetActiveSessions(int sessions) { active_sessions_->Set(static_cast<double>(sessions)); }

void ServerMetrics::SetQueueDepth(int depth) { queue_depth_->Set(static_cast<double>(depth)); }

void ServerMetrics::RecordBatch(int rows) {
  if (rows > 0) batch_size_->Observe(static_cast<double>(rows));
}

ServerMetrics::InflightRequest::InflightRequest(prometheus::Gauge* gauge) : gauge_(gauge) {
  if (gauge_ != nullptr) gauge_->Increment();
}

ServerMetrics::InflightRequest::InflightRequest(InflightRequest&& other) noexcept
    : gauge_(std::exchange(other.gauge_, nullptr)) {}

ServerMetrics::InflightRequest& ServerMetrics::InflightRequest::operator=(InflightRequest&& other) noexcept {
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

Result<JoinSample> ServerMetrics::RecordJoin(std::string_view method, const float* previous_last, const float* new_head,
                                             int dim) {
  return smoothness_->RecordJoin(MethodLabel(method), previous_last, new_head, dim);
}

}  // namespace seam
