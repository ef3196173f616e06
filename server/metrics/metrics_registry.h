// MetricsRegistry: the project's metric families on prometheus-cpp (Debian's
// prometheus-cpp-dev 1.0.1, core library only), with errors as values and a deterministic
// text rendering.
//
// Contract
// - prometheus-cpp does the work: prometheus::Registry holds the families, prometheus::Counter,
//   Gauge and Histogram hold the values, and prometheus::TextSerializer writes the text
//   exposition format 0.0.4. Callers update the prometheus-cpp objects directly.
// - What this adds, and prometheus-cpp lacks:
//   * Creation returns Status/Result and never throws: names and buckets are checked first,
//     and any exception prometheus-cpp still throws (std::invalid_argument, bad_alloc) is
//     caught here and becomes INTERNAL. Families and their children are created at startup
//     or when a label value is first seen; updates do not throw.
//   * A family declares its label names. Every child gives one value per name, in that
//     order (prometheus-cpp itself would take any label map per child).
//   * Rendering is deterministic and complete: families sorted by name, children by label
//     values in declared order (byte order), labels in declared order (then `le`). A family
//     with no children still renders its "# HELP" and "# TYPE" lines, and a family with no
//     label names has its one child from creation, so it renders 0 from the start.
// - Names: metric names [a-zA-Z_:][a-zA-Z0-9_:]*, label names [a-zA-Z_][a-zA-Z0-9_]*,
//   neither starting with "__" (prometheus::CheckMetricName / CheckLabelName). Label names
//   are unique within a family, and a histogram may not use "le". A histogram named X also
//   claims X_bucket, X_sum and X_count, so no other family may take those names. A bad name
//   is INVALID_ARGUMENT and a taken one ALREADY_EXISTS, each naming the metric.
// - Help text is written verbatim (TextSerializer does not escape it), so it may not
//   contain a backslash or a newline (INVALID_ARGUMENT). Label values are any bytes;
//   TextSerializer escapes backslash, double quote and newline. It does not check UTF-8, so
//   callers that take label values from outside bound and sanitize them (ServerMetrics
//   does).
// - Units are Prometheus base units: durations in seconds, so histograms of latencies take
//   bucket upper bounds in seconds. Bounds are finite and strictly increasing; the "+Inf"
//   bucket is implicit. An empty list is allowed (only "+Inf"). A value v lands in the
//   first bucket whose bound is >= v ("le").
// - Values as prometheus-cpp 1.0.1 keeps and prints them: counters and gauges are atomic
//   doubles (integral counts exact up to 2^53); Counter::Increment(v) ignores v < 0 but
//   not NaN, and Histogram::Observe does not filter NaN (it would land in the first bucket
//   and turn _sum into NaN), so callers pass finite values. Numbers print as std::ostream
//   does with precision 16 in the classic locale (like printf "%.16g": "0.0001", "1e-05",
//   "30", "0.3" for 0.1 + 0.2), and "+Inf", "-Inf", "Nan". A histogram renders _count,
//   _sum, then its cumulative buckets ending with le="+Inf".
// - Children live until their family's Remove(child), which destroys them (prometheus-cpp
//   frees the object): a caller keeping a child pointer must not Remove it. Families live
//   as long as the registry.
// Thread-safety: everything may be called concurrently. Counter and gauge updates are
// lock-free atomics (prometheus-cpp's CAS loop on a double); Histogram::Observe takes that
// histogram's own mutex, so a scrape sees its buckets, sum and count agree. WithLabels and
// Remove take the family's mutex (prometheus-cpp's). Registration and rendering take the
// registry's mutexes; rendering also takes each family's and each histogram's mutex.
#pragma once

#include <initializer_list>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/metric_type.h>
#include <prometheus/registry.h>

#include "common/status.h"

namespace seam {

// What every family declares, whatever its metric type; the registry renders through it.
class MetricFamilyBase {
 public:
  virtual ~MetricFamilyBase() = default;
  MetricFamilyBase(const MetricFamilyBase&) = delete;
  MetricFamilyBase& operator=(const MetricFamilyBase&) = delete;

  const std::string& name() const { return name_; }
  const std::string& help() const { return help_; }
  const std::vector<std::string>& label_names() const { return label_names_; }
  prometheus::MetricType type() const { return type_; }

 protected:
  MetricFamilyBase(std::string name, std::string help, prometheus::MetricType type,
                   std::vector<std::string> label_names)
      : name_(std::move(name)), help_(std::move(help)), type_(type), label_names_(std::move(label_names)) {}

 private:
  std::string name_;
  std::string help_;
  prometheus::MetricType type_;
  std::vector<std::string> label_names_;
};

// One family of prometheus::Counter, Gauge or Histogram, with its declared label names.
template <typename T>
class MetricFamily final : public MetricFamilyBase {
 public:
  using LabelValues = std::initializer_list<std::string_view>;

  // The child for these label values (one per declared name, in order), created on first
  // use; the same pointer on every later call until Remove. INVALID_ARGUMENT, naming the
  // metric, if the number of values differs from the label names.
  Result<T*> WithLabels(LabelValues values);

  // Stops rendering `child` and destroys it (prometheus-cpp's Family::Remove); a later
  // WithLabels with the same values makes a fresh child. A pointer not from this family
  // is ignored.
  void Remove(T* child);

 private:
  friend class MetricsRegistry;
  MetricFamily(prometheus::Family<T>* family, std::string name, std::string help, std::vector<std::string> label_names,
               std::vector<double> upper_bounds);

  prometheus::Family<T>* family_;     // owned by the registry's prometheus::Registry
  std::vector<double> upper_bounds_;  // histograms only
};

extern template class MetricFamily<prometheus::Counter>;
extern template class MetricFamily<prometheus::Gauge>;
extern template class MetricFamily<prometheus::Histogram>;

using CounterFamily = MetricFamily<prometheus::Counter>;
using GaugeFamily = MetricFamily<prometheus::Gauge>;
using HistogramFamily = MetricFamily<prometheus::Histogram>;

class MetricsRegistry {
 public:
  MetricsRegistry() = default;
  MetricsRegistry(const MetricsRegistry&) = delete;
  MetricsRegistry& operator=(const MetricsRegistry&) = delete;

  Result<CounterFamily*> AddCounter(std::string_view name, std::string_view help,
                                    std::vector<std::string> label_names = {});
  Result<GaugeFamily*> AddGauge(std::string_view name, std::string_view help,
                                std::vector<std::string> label_names = {});
  Result<HistogramFamily*> AddHistogram(std::string_view name, std::string_view help,
                                        std::vector<std::string> label_names, std::vector<double> upper_bounds);

  // The whole registry in text exposition format 0.0.4 (prometheus::TextSerializer), each
  // line ending in '\n', ordered as the contract says.
  std::string RenderPrometheusText() const;

 private:
  template <typename T>
  Result<MetricFamily<T>*> Add(std::string_view name, std::string_view help, std::vector<std::string> label_names,
                               std::vector<double> upper_bounds);

  mutable std::mutex mu_;
  // Owns the prometheus-cpp families that families_ points into (declared first, so it is
  // destroyed last). Throw: a second family of the same name is an error, never a merge.
  prometheus::Registry registry_{prometheus::Registry::InsertBehavior::Throw};
  std::map<std::string, std::unique_ptr<MetricFamilyBase>, std::less<>> families_;  // guarded by mu_
  std::set<std::string, std::less<>> claimed_names_;  // guarded by mu_: every sample name in use
};

}  // namespace seam
