#include "server/metrics/metrics_registry.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <type_traits>
#include <utility>

#include <prometheus/check_names.h>
#include <prometheus/metric_family.h>
#include <prometheus/text_serializer.h>

namespace seam {
namespace {

std::string Quoted(std::string_view text) { return "'" + std::string(text) + "'"; }

Status CheckNames(std::string_view metric, const std::vector<std::string>& label_names, bool histogram) {
  if (!prometheus::CheckMetricName(std::string(metric))) {
    return InvalidArgumentError("metric name " + Quoted(metric) +
                                " is not [a-zA-Z_:][a-zA-Z0-9_:]* or starts with \"__\"");
  }
  std::set<std::string_view> seen;
  for (const std::string& label : label_names) {
    if (!prometheus::CheckLabelName(label)) {
      return InvalidArgumentError("metric " + Quoted(metric) + ": label name " + Quoted(label) +
                                  " is not [a-zA-Z_][a-zA-Z0-9_]* or starts with \"__\"");
    }
    if (histogram && label == "le") {
      return InvalidArgumentError("metric " + Quoted(metric) + ": label name 'le' is the histogram's own");
    }
    if (!seen.insert(label).second) {
      return InvalidArgumentError("metric " + Quoted(metric) + ": label name " + Quoted(label) + " is repeated");
    }
  }
  return Status::Ok();
}

Status CheckHelp(std::string_view metric, std::string_view help) {
  if (help.find_first_of("\\\n") != std::string_view::npos) {
    return InvalidArgumentError("metric " + Quoted(metric) +
                                ": help text may not contain a backslash or a newline (it is written verbatim)");
  }
  return Status::Ok();
}

Status CheckBuckets(std::string_view metric, const std::vector<double>& upper_bounds) {
  for (size_t i = 0; i < upper_bounds.size(); ++i) {
    if (!std::isfinite(upper_bounds[i])) {
      return InvalidArgumentError("histogram " + Quoted(metric) + ": bucket bound " + std::to_string(i) +
                                  " is not finite (+Inf is implicit)");
    }
    if (i > 0 && !(upper_bounds[i] > upper_bounds[i - 1])) {
      return InvalidArgumentError("histogram " + Quoted(metric) + ": bucket bounds must be strictly increasing");
    }
  }
  return Status::Ok();
}

// The sample names a family writes, all of which it claims.
std::vector<std::string> SampleNames(std::string_view name, prometheus::MetricType type) {
  std::string base(name);
  if (type != prometheus::MetricType::Histogram) return {base};
  return {base, base + "_bucket", base + "_sum", base + "_count"};
}

template <typename T>
prometheus::detail::Builder<T> NewBuilder() {
  if constexpr (std::is_same_v<T, prometheus::Counter>) {
    return prometheus::BuildCounter();
  } else if constexpr (std::is_same_v<T, prometheus::Gauge>) {
    return prometheus::BuildGauge();
  } else {
    return prometheus::BuildHistogram();
  }
}

// Labels in the family's declared order (prometheus-cpp collects them in name order), then
// children by their label values, byte order.
void PutInDeclaredOrder(const std::vector<std::string>& label_names, std::vector<prometheus::ClientMetric>* children) {
  const auto rank = [&label_names](const prometheus::ClientMetric::Label& label) {
    return std::find(label_names.begin(), label_names.end(), label.name) - label_names.begin();
  };
  for (prometheus::ClientMetric& child : *children) {
    std::stable_sort(child.label.begin(), child.label.end(),
                     [&rank](const auto& a, const auto& b) { return rank(a) < rank(b); });
  }
  std::sort(children->begin(), children->end(),
            [](const prometheus::ClientMetric& a, const prometheus::ClientMetric& b) {
              return std::lexicographical_compare(a.label.begin(), a.label.end(), b.label.begin(), b.label.end(),
                                                  [](const auto& x, const auto& y) { return x.value < y.value; });
            });
}

}  // namespace

template <typename T>
MetricFamily<T>::MetricFamily(prometheus::Family<T>* family, std::string name, std::string help,
                              std::vector<std::string> label_names, std::vector<double> upper_bounds)
    : MetricFamilyBase(std::move(name), std::move(help), T::metric_type, std::move(label_names)),
      family_(family),
      upper_bounds_(std::move(upper_bounds)) {}

template <typename T>
Result<T*> MetricFamily<T>::WithLabels(LabelValues values) {
  if (values.size() != label_names().size()) {
    return InvalidArgumentError("metric " + Quoted(name()) + ": " + std::to_string(values.size()) +
                                " label values for " + std::to_string(label_names().size()) + " label names");
  }
  try {
    prometheus::Labels labels;
    auto value = values.begin();
    for (const std::string& label : label_names()) labels.emplace(label, std::string(*value++));
    if constexpr (std::is_same_v<T, prometheus::Histogram>) {
      return &family_->Add(labels, upper_bounds_);
    } else {
      return &family_->Add(labels);
    }
  } catch (const std::exception& e) {
    return InternalError("metric " + Quoted(name()) + ": prometheus-cpp: " + e.what());
  }
}

template <typename T>
void MetricFamily<T>::Remove(T* child) {
  family_->Remove(child);
}

template class MetricFamily<prometheus::Counter>;
template class MetricFamily<prometheus::Gauge>;
template class MetricFamily<prometheus::Histogram>;

template <typename T>
Result<MetricFamily<T>*> MetricsRegistry::Add(std::string_view name, std::string_view help,
                                              std::vector<std::string> label_names, std::vector<double> upper_bounds) {
  const prometheus::MetricType type = T::metric_type;
  const bool histogram = type == prometheus::MetricType::Histogram;
  SEAM_RETURN_IF_ERROR(CheckNames(name, label_names, histogram));
  SEAM_RETURN_IF_ERROR(CheckHelp(name, help));
  if (histogram) SEAM_RETURN_IF_ERROR(CheckBuckets(name, upper_bounds));
  const std::vector<std::string> samples = SampleNames(name, type);

  std::lock_guard<std::mutex> lock(mu_);
  for (const std::string& sample : samples) {
    if (claimed_names_.count(sample) > 0) {
      return Status(StatusCode::kAlreadyExists,
                    "metric " + Quoted(name) + ": the sample name " + Quoted(sample) + " is taken");
    }
  }
  prometheus::Family<T>* added = nullptr;
  try {
    added = &NewBuilder<T>().Name(std::string(name)).Help(std::string(help)).Register(registry_);
  } catch (const std::exception& e) {
    return InternalError("metric " + Quoted(name) + ": prometheus-cpp: " + e.what());
  }
  std::unique_ptr<MetricFamily<T>> family(new MetricFamily<T>(added, std::string(name), std::string(help),
                                                              std::move(label_names), std::move(upper_bounds)));
  if (family->label_names().empty()) {
    const Result<T*> only_child = family->WithLabels({});
    if (!only_child.ok()) {
      registry_.Remove(*added);
      return only_child.status();
    }
  }
  claimed_names_.insert(samples.begin(), samples.end());
  MetricFamily<T>* raw = family.get();
  families_.emplace(std::string(name), std::move(family));
  return raw;
}

Result<CounterFamily*> MetricsRegistry::AddCounter(std::string_view name, std::string_view help,
                                                   std::vector<std::string> label_names) {
  return Add<prometheus::Counter>(name, help, std::move(label_names), {});
}

Result<GaugeFamily*> MetricsRegistry::AddGauge(std::string_view name, std::string_view help,
                                               std::vector<std::string> label_names) {
  return Add<prometheus::Gauge>(name, help, std::move(label_names), {});
}

Result<HistogramFamily*> MetricsRegistry::AddHistogram(std::string_view name, std::string_view help,
                                                       std::vector<std::string> label_names,
                                                       std::vector<double> upper_bounds) {
  return Add<prometheus::Histogram>(name, help, std::move(label_names), std::move(upper_bounds));
}

std::string MetricsRegistry::RenderPrometheusText() const {
  std::vector<prometheus::MetricFamily> ordered;
  {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<prometheus::MetricFamily> collected = registry_.Collect();  // families with children only
    std::map<std::string, size_t, std::less<>> by_name;
    for (size_t i = 0; i < collected.size(); ++i) by_name.emplace(collected[i].name, i);
    ordered.reserve(families_.size());
    for (const auto& [name, declared] : families_) {  // by name
      const auto it = by_name.find(name);
      if (it == by_name.end()) {
        prometheus::MetricFamily empty;  // still declares its HELP and TYPE
        empty.name = name;
        empty.help = declared->help();
        empty.type = declared->type();
        ordered.push_back(std::move(empty));
      } else {
        ordered.push_back(std::move(collected[it->second]));
        PutInDeclaredOrder(declared->label_names(), &ordered.back().metric);
      }
    }
  }
  return prometheus::TextSerializer().Serialize(ordered);
}

}  // namespace seam
