#include "server/metrics/metrics_registry.h"

#include <algorithm>
#include <array>
#include <cassert>
#include <charconv>
#include <cmath>
#include <limits>
#include <utility>

namespace seam {
namespace {

// C++17 has no fetch_add for atomic<double>; a CAS loop is lock-free on every platform we
// build for, and contention on one metric is rare enough that retries stay cheap.
void AtomicAdd(std::atomic<double>& target, double amount) {
  double current = target.load(std::memory_order_relaxed);
  while (!target.compare_exchange_weak(current, current + amount, std::memory_order_relaxed,
                                       std::memory_order_relaxed)) {
  }
}

void AppendDouble(double value, std::string* out) {
  if (std::isnan(value)) {
    out->append("NaN");
    return;
  }
  if (std::isinf(value)) {
    out->append(value > 0 ? "+Inf" : "-Inf");
    return;
  }
  // Spelled as Go's strconv.FormatFloat(v, 'g', -1, 64), which Prometheus' own client
  // library uses: the shortest digits that round-trip, in %e form when the decimal
  // exponent is < -4 or >= 6, else %f ("0.0002", "1e-05", "1.5e+06"). It matters for
  // `le`, which Prometheus matches as a string: our buckets read as a Go server's would.
  std::array<char, 40> buffer{};
  const auto result = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value,
                                    std::chars_format::scientific);
  const std::string_view sci(buffer.data(), static_cast<size_t>(result.ptr - buffer.data()));
  // sci is "[-]d[.ddd]e±XX".
  const size_t e_pos = sci.find('e');
  std::string_view mantissa = sci.substr(0, e_pos);
  int exponent = 0;
  std::from_chars(sci.data() + e_pos + (sci[e_pos + 1] == '+' ? 2 : 1), sci.data() + sci.size(),
                  exponent);
  if (!mantissa.empty() && mantissa[0] == '-') {
    out->push_back('-');
    mantissa.remove_prefix(1);
  }
  std::string digits;
  for (const char c : mantissa) {
    if (c != '.') digits.push_back(c);
  }
  if (exponent < -4 || exponent >= 6) {
    out->push_back(digits[0]);
    if (digits.size() > 1) {
      out->push_back('.');
      out->append(digits, 1, std::string::npos);
    }
    out->push_back('e');
    out->push_back(exponent < 0 ? '-' : '+');
    const int magnitude = exponent < 0 ? -exponent : exponent;
    if (magnitude < 10) out->push_back('0');
    out->append(std::to_string(magnitude));
  } else if (exponent < 0) {
    out->append("0.");
    out->append(static_cast<size_t>(-exponent - 1), '0');
    out->append(digits);
  } else {
    const auto integer_digits = static_cast<size_t>(exponent) + 1;
    if (digits.size() <= integer_digits) {
      out->append(digits);
      out->append(integer_digits - digits.size(), '0');
    } else {
      out->append(digits, 0, integer_digits);
      out->push_back('.');
      out->append(digits, integer_digits, std::string::npos);
    }
  }
}

void AppendUint(uint64_t value, std::string* out) {
  std::array<char, 24> buffer{};
  const auto result = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
  out->append(buffer.data(), result.ptr);
}

void AppendEscapedHelp(std::string_view help, std::string* out) {
  for (const char c : help) {
    if (c == '\\') {
      out->append("\\\\");
    } else if (c == '\n') {
      out->append("\\n");
    } else {
      out->push_back(c);
    }
  }
}

void AppendEscapedLabelValue(std::string_view value, std::string* out) {
  for (const char c : value) {
    if (c == '\\') {
      out->append("\\\\");
    } else if (c == '"') {
      out->append("\\\"");
    } else if (c == '\n') {
      out->append("\\n");
    } else {
      out->push_back(c);
    }
  }
}

// One sample line: name{labels[,extra]} value. `labels` is already rendered.
void AppendSampleStart(const std::string& name, const std::string& labels,
                       std::string_view extra_label, std::string* out) {
  out->append(name);
  if (!labels.empty() || !extra_label.empty()) {
    out->push_back('{');
    out->append(labels);
    if (!labels.empty() && !extra_label.empty()) out->push_back(',');
    out->append(extra_label);
    out->push_back('}');
  }
  out->push_back(' ');
}

bool IsValidUtf8(std::string_view s) {
  size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    size_t extra = 0;
    uint32_t code_point = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0) == 0xC0) {
      extra = 1;
      code_point = c & 0x1Fu;
    } else if ((c & 0xF0) == 0xE0) {
      extra = 2;
      code_point = c & 0x0Fu;
    } else if ((c & 0xF8) == 0xF0) {
      extra = 3;
      code_point = c & 0x07u;
    } else {
      return false;
    }
    if (i + extra >= s.size()) return false;  // truncated sequence
    for (size_t k = 1; k <= extra; ++k) {
      const auto cont = static_cast<unsigned char>(s[i + k]);
      if ((cont & 0xC0) != 0x80) return false;
      code_point = (code_point << 6) | (cont & 0x3Fu);
    }
    // Reject overlong forms, surrogates and values past U+10FFFF.
    static constexpr std::array<uint32_t, 4> kMinForLength = {0, 0x80, 0x800, 0x10000};
    if (code_point < kMinForLength[extra] || code_point > 0x10FFFF ||
        (code_point >= 0xD800 && code_point <= 0xDFFF)) {
      return false;
    }
    i += extra + 1;
  }
  return true;
}

int CompareKeys(const std::vector<std::string>& a, std::initializer_list<std::string_view> b) {
  auto it_b = b.begin();
  for (const std::string& value : a) {
    if (it_b == b.end()) return 1;
    const int c = std::string_view(value).compare(*it_b);
    if (c != 0) return c;
    ++it_b;
  }
  return it_b == b.end() ? 0 : -1;
}

Status ValidateLabelNames(std::string_view metric, const std::vector<std::string>& names,
                          bool is_histogram) {
  for (size_t i = 0; i < names.size(); ++i) {
    const std::string& label = names[i];
    if (!IsValidLabelName(label)) {
      return InvalidArgumentError("metric '" + std::string(metric) + "': label name '" + label +
                                  "' is not a valid Prometheus label name "
                                  "([a-zA-Z_][a-zA-Z0-9_]*, no leading \"__\")");
    }
    if (is_histogram && label == "le") {
      return InvalidArgumentError("histogram '" + std::string(metric) +
                                  "': the label name 'le' is reserved for buckets");
    }
    for (size_t j = 0; j < i; ++j) {
      if (names[j] == label) {
        return InvalidArgumentError("metric '" + std::string(metric) + "': label name '" + label +
                                    "' appears twice");
      }
    }
  }
  return Status::Ok();
}

}  // namespace

bool IsValidMetricName(std::string_view name) {
  if (name.empty()) return false;
  for (size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    const bool letter = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || c == ':';
    const bool digit = c >= '0' && c <= '9';
    if (!(letter || (i > 0 && digit))) return false;
  }
  return true;
}

bool IsValidLabelName(std::string_view name) {
  if (name.empty() || name.substr(0, 2) == "__") return false;
  for (size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    const bool letter = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_';
    const bool digit = c >= '0' && c <= '9';
    if (!(letter || (i > 0 && digit))) return false;
  }
  return true;
}

// ---- Counter ----

void Counter::Add(double amount) {
  // `!(amount > 0)` also catches NaN; zero is a no-op either way.
  if (!(amount > 0.0)) return;
  AtomicAdd(fractional_, amount);
}

double Counter::Value() const {
  return static_cast<double>(integral_.load(std::memory_order_relaxed)) +
         fractional_.load(std::memory_order_relaxed);
}

void Counter::AppendSamples(const std::string& name, const std::string& labels,
                            std::string* out) const {
  AppendSampleStart(name, labels, {}, out);
  const uint64_t integral = integral_.load(std::memory_order_relaxed);
  const double fractional = fractional_.load(std::memory_order_relaxed);
  if (fractional == 0.0) {
    AppendUint(integral, out);
  } else {
    AppendDouble(static_cast<double>(integral) + fractional, out);
  }
  out->push_back('\n');
}

// ---- Gauge ----

void Gauge::Increment(double amount) { AtomicAdd(value_, amount); }

void Gauge::AppendSamples(const std::string& name, const std::string& labels,
                          std::string* out) const {
  AppendSampleStart(name, labels, {}, out);
  AppendDouble(Value(), out);
  out->push_back('\n');
}

// ---- Histogram ----

Histogram::Histogram(std::vector<double> upper_bounds)
    : upper_bounds_(std::move(upper_bounds)),
      bucket_counts_(new std::atomic<uint64_t>[upper_bounds_.size() + 1]) {
  assert(std::is_sorted(upper_bounds_.begin(), upper_bounds_.end()));
  for (size_t i = 0; i <= upper_bounds_.size(); ++i) {
    bucket_counts_[i].store(0, std::memory_order_relaxed);
  }
}

void Histogram::Observe(double value) {
  if (std::isnan(value)) return;
  // First bound >= value: Prometheus buckets are "less than or equal".
  const auto it = std::lower_bound(upper_bounds_.begin(), upper_bounds_.end(), value);
  const auto index = static_cast<size_t>(it - upper_bounds_.begin());
  bucket_counts_[index].fetch_add(1, std::memory_order_relaxed);
  AtomicAdd(sum_, value);
}

Histogram::Snapshot Histogram::Read() const {
  Snapshot snapshot;
  snapshot.upper_bounds = upper_bounds_;
  snapshot.cumulative_counts.resize(upper_bounds_.size() + 1);
  uint64_t running = 0;
  for (size_t i = 0; i <= upper_bounds_.size(); ++i) {
    running += bucket_counts_[i].load(std::memory_order_relaxed);
    snapshot.cumulative_counts[i] = running;
  }
  // The count comes from the buckets read above, so the "+Inf" bucket and _count agree
  // even while writers run.
  snapshot.count = running;
  snapshot.sum = sum_.load(std::memory_order_relaxed);
  return snapshot;
}

void Histogram::AppendSamples(const std::string& name, const std::string& labels,
                              std::string* out) const {
  const Snapshot snapshot = Read();
  const std::string bucket_name = name + "_bucket";
  std::string le;
  for (size_t i = 0; i <= snapshot.upper_bounds.size(); ++i) {
    le.assign("le=\"");
    if (i < snapshot.upper_bounds.size()) {
      AppendDouble(snapshot.upper_bounds[i], &le);
    } else {
      le.append("+Inf");
    }
    le.push_back('"');
    AppendSampleStart(bucket_name, labels, le, out);
    AppendUint(snapshot.cumulative_counts[i], out);
    out->push_back('\n');
  }
  AppendSampleStart(name + "_sum", labels, {}, out);
  AppendDouble(snapshot.sum, out);
  out->push_back('\n');
  AppendSampleStart(name + "_count", labels, {}, out);
  AppendUint(snapshot.count, out);
  out->push_back('\n');
}

// ---- MetricFamilyBase ----

void MetricFamilyBase::AppendText(std::string* out) const {
  out->append("# HELP ");
  out->append(name_);
  out->push_back(' ');
  AppendEscapedHelp(help_, out);
  out->append("\n# TYPE ");
  out->append(name_);
  out->push_back(' ');
  out->append(type_name());
  out->push_back('\n');
  AppendSamples(out);
}

// ---- MetricFamily<T> ----

template <typename T>
MetricFamily<T>::MetricFamily(std::string name, std::string help,
                              std::vector<std::string> label_names, Factory factory)
    : MetricFamilyBase(std::move(name), std::move(help), std::move(label_names)),
      factory_(std::move(factory)),
      detached_(factory_()) {}

template <typename T>
bool MetricFamily<T>::KeyLess::operator()(const std::vector<std::string>& a,
                                          const std::vector<std::string>& b) const {
  return a < b;
}

template <typename T>
bool MetricFamily<T>::KeyLess::operator()(const std::vector<std::string>& a,
                                          const LabelValues& b) const {
  return CompareKeys(a, b) < 0;
}

template <typename T>
bool MetricFamily<T>::KeyLess::operator()(const LabelValues& a,
                                          const std::vector<std::string>& b) const {
  return CompareKeys(b, a) > 0;
}

template <typename T>
Result<T*> MetricFamily<T>::TryWithLabels(LabelValues values) {
  {
    std::shared_lock<std::shared_mutex> lock(mu_);
    const auto it = children_.find(values);
    if (it != children_.end()) return it->second.metric.get();
  }
  if (values.size() != label_names().size()) {
    return InvalidArgumentError("metric '" + name() + "' has " +
                                std::to_string(label_names().size()) + " label(s) but got " +
                                std::to_string(values.size()) + " value(s)");
  }
  size_t index = 0;
  for (const std::string_view value : values) {
    if (!IsValidUtf8(value)) {
      return InvalidArgumentError("metric '" + name() + "': the value of label '" +
                                  label_names()[index] + "' is not valid UTF-8");
    }
    ++index;
  }
  std::unique_lock<std::shared_mutex> lock(mu_);
  // Another thread may have created it between the two locks.
  const auto it = children_.find(values);
  if (it != children_.end()) return it->second.metric.get();

  Child child;
  index = 0;
  for (const std::string_view value : values) {
    if (index > 0) child.rendered_labels.push_back(',');
    child.rendered_labels.append(label_names()[index]);
    child.rendered_labels.append("=\"");
    AppendEscapedLabelValue(value, &child.rendered_labels);
    child.rendered_labels.push_back('"');
    ++index;
  }
  child.metric = factory_();
  T* metric = child.metric.get();
  children_.emplace(std::vector<std::string>(values.begin(), values.end()), std::move(child));
  return metric;
}

template <typename T>
T& MetricFamily<T>::WithLabels(LabelValues values) {
  Result<T*> child = TryWithLabels(values);
  assert(child.ok() && "MetricFamily::WithLabels: bad label values (see TryWithLabels)");
  return child.ok() ? *child.value() : *detached_;
}

template <typename T>
bool MetricFamily<T>::Remove(LabelValues values) {
  std::unique_lock<std::shared_mutex> lock(mu_);
  const auto it = children_.find(values);
  if (it == children_.end()) return false;
  // Kept alive, not destroyed: callers may still hold the reference.
  retired_.push_back(std::move(it->second.metric));
  children_.erase(it);
  return true;
}

template <typename T>
size_t MetricFamily<T>::size() const {
  std::shared_lock<std::shared_mutex> lock(mu_);
  return children_.size();
}

template <typename T>
void MetricFamily<T>::AppendSamples(std::string* out) const {
  std::shared_lock<std::shared_mutex> lock(mu_);
  for (const auto& [key, child] : children_) {
    child.metric->AppendSamples(name(), child.rendered_labels, out);
  }
}

template <>
std::string_view MetricFamily<Counter>::type_name() const {
  return "counter";
}
template <>
std::string_view MetricFamily<Gauge>::type_name() const {
  return "gauge";
}
template <>
std::string_view MetricFamily<Histogram>::type_name() const {
  return "histogram";
}

template class MetricFamily<Counter>;
template class MetricFamily<Gauge>;
template class MetricFamily<Histogram>;

// ---- MetricsRegistry ----

MetricsRegistry::~MetricsRegistry() = default;

Status MetricsRegistry::Register(std::unique_ptr<MetricFamilyBase> family,
                                 const std::vector<std::string>& sample_names) {
  std::lock_guard<std::mutex> lock(mu_);
  if (families_.count(family->name()) > 0) {
    return Status(StatusCode::kAlreadyExists,
                  "metric '" + family->name() + "' is already registered");
  }
  for (const std::string& sample : sample_names) {
    if (claimed_names_.count(sample) > 0) {
      return Status(StatusCode::kAlreadyExists, "metric '" + family->name() +
                                                    "': the sample name '" + sample +
                                                    "' is already used by another metric");
    }
  }
  claimed_names_.insert(sample_names.begin(), sample_names.end());
  const std::string name = family->name();
  families_.emplace(name, std::move(family));
  return Status::Ok();
}

namespace {

// The one message for a bad family name, shared by every Add*.
Status CheckMetricName(std::string_view name) {
  if (IsValidMetricName(name)) return Status::Ok();
  return InvalidArgumentError("metric name '" + std::string(name) +
                              "' is not a valid Prometheus name ([a-zA-Z_:][a-zA-Z0-9_:]*)");
}

}  // namespace

Result<CounterFamily*> MetricsRegistry::AddCounter(std::string_view name, std::string_view help,
                                                   std::vector<std::string> label_names) {
  SEAM_RETURN_IF_ERROR(CheckMetricName(name));
  SEAM_RETURN_IF_ERROR(ValidateLabelNames(name, label_names, /*is_histogram=*/false));
  const bool no_labels = label_names.empty();
  std::unique_ptr<CounterFamily> family(
      new CounterFamily(std::string(name), std::string(help), std::move(label_names),
                        [] { return std::make_unique<Counter>(); }));
  CounterFamily* raw = family.get();
  if (no_labels) raw->WithLabels({});
  SEAM_RETURN_IF_ERROR(Register(std::move(family), {std::string(name)}));
  return raw;
}

Result<GaugeFamily*> MetricsRegistry::AddGauge(std::string_view name, std::string_view help,
                                               std::vector<std::string> label_names) {
  SEAM_RETURN_IF_ERROR(CheckMetricName(name));
  SEAM_RETURN_IF_ERROR(ValidateLabelNames(name, label_names, /*is_histogram=*/false));
  const bool no_labels = label_names.empty();
  std::unique_ptr<GaugeFamily> family(new GaugeFamily(std::string(name), std::string(help),
                                                      std::move(label_names),
                                                      [] { return std::make_unique<Gauge>(); }));
  GaugeFamily* raw = family.get();
  if (no_labels) raw->WithLabels({});
  SEAM_RETURN_IF_ERROR(Register(std::move(family), {std::string(name)}));
  return raw;
}

Result<HistogramFamily*> MetricsRegistry::AddHistogram(std::string_view name, std::string_view help,
                                                       std::vector<std::string> label_names,
                                                       std::vector<double> upper_bounds) {
  SEAM_RETURN_IF_ERROR(CheckMetricName(name));
  SEAM_RETURN_IF_ERROR(ValidateLabelNames(name, label_names, /*is_histogram=*/true));
  for (size_t i = 0; i < upper_bounds.size(); ++i) {
    if (!std::isfinite(upper_bounds[i])) {
      return InvalidArgumentError("histogram '" + std::string(name) + "': bucket bound " +
                                  std::to_string(i) +
                                  " is not finite (the +Inf bucket is implicit)");
    }
    if (i > 0 && !(upper_bounds[i] > upper_bounds[i - 1])) {
      return InvalidArgumentError("histogram '" + std::string(name) +
                                  "': bucket bounds must be strictly increasing, but bound " +
                                  std::to_string(i) + " is not above bound " +
                                  std::to_string(i - 1));
    }
  }
  const bool no_labels = label_names.empty();
  std::unique_ptr<HistogramFamily> family(new HistogramFamily(
      std::string(name), std::string(help), std::move(label_names),
      [bounds = std::move(upper_bounds)] { return std::make_unique<Histogram>(bounds); }));
  HistogramFamily* raw = family.get();
  if (no_labels) raw->WithLabels({});
  const std::string base(name);
  SEAM_RETURN_IF_ERROR(
      Register(std::move(family), {base, base + "_bucket", base + "_sum", base + "_count"}));
  return raw;
}

std::string MetricsRegistry::RenderPrometheusText() const {
  std::string out;
  std::lock_guard<std::mutex> lock(mu_);
  for (const auto& [name, family] : families_) family->AppendText(&out);
  return out;
}

}  // namespace seam
