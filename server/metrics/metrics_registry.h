// MetricsRegistry: Prometheus-style metric families (counters, gauges, histograms) with
// labels, rendered in the Prometheus text exposition format 0.0.4.
//
// Contract
// - A registry owns families; a family owns one child metric per distinct tuple of label
//   values. Every pointer or reference handed out (families and children) stays valid, at
//   the same address, for the registry's lifetime, also after Remove(). So a caller
//   resolves a label set once, keeps the child, and updates it on the hot path with no
//   lookup at all.
// - Names follow Prometheus's rules. Metric names: [a-zA-Z_:][a-zA-Z0-9_:]*. Label names:
//   [a-zA-Z_][a-zA-Z0-9_]*, not starting with "__" (reserved), unique within a family; a
//   histogram may not use "le". A histogram named X also claims X_bucket, X_sum and
//   X_count, so no other family may take those names. A bad name is INVALID_ARGUMENT and a
//   taken one ALREADY_EXISTS, each naming the metric.
// - Label values are any valid UTF-8 (the empty string included). The number of values
//   must equal the family's number of label names.
// - Units are Prometheus base units: durations in seconds, so histograms of latencies take
//   bucket upper bounds in seconds. Bounds are finite and strictly increasing; the "+Inf"
//   bucket is implicit. An empty list is allowed (only "+Inf").
// - Counters never go down: Add() of a negative or NaN amount is ignored, not applied. A
//   histogram ignores NaN observations (they would turn _sum into NaN for good).
// - Rendering is deterministic: families sorted by name, children by label values (byte
//   order), labels in the family's declared order, one "# HELP" and one "# TYPE" line per
//   family (also for a labelled family with no children yet). Histogram buckets are
//   cumulative, end with le="+Inf", and _count equals the "+Inf" bucket. Integer-valued
//   counters and bucket counts print exactly (also past 2^53); every other value, bucket
//   bounds (`le`) included, prints as Go's strconv.FormatFloat(v, 'g', -1, 64) does, as
//   Prometheus' own client does: shortest round-trip digits, "0.0002", "1e-05",
//   "1.5e+06", "+Inf", "-Inf", "NaN". (Prometheus matches `le` as a string, so matching
//   the Go spelling keeps bucket series stable across client libraries.) HELP text
//   escapes backslash and newline; label values escape backslash, double quote, newline.
// - A scrape reads each atomic once without stopping writers: a histogram scraped during
//   an Observe() may show the new count without the new sum (never buckets disagreeing
//   with _count). Prometheus tolerates this; it is the price of lock-free updates.
// Thread-safety: everything may be called concurrently. Child updates are lock-free
// atomics (relaxed ordering; no lock at all). WithLabels takes the family's shared lock,
// and its exclusive lock only the first time a label set is seen. Registration and
// rendering take the registry's mutex; rendering also takes each family's shared lock.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <initializer_list>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <shared_mutex>
#include <string>
#include <string_view>
#include <vector>

#include "server/common/status.h"

namespace seam {

// A monotonic counter. Integer increments take a single fetch_add, and integral totals
// render exactly (beyond 2^53); fractional amounts accumulate in a separate double.
class Counter {
 public:
  Counter() = default;
  Counter(const Counter&) = delete;
  Counter& operator=(const Counter&) = delete;

  void Increment(uint64_t n = 1) { integral_.fetch_add(n, std::memory_order_relaxed); }
  // Adds a non-negative amount (e.g. seconds of CPU time). Negative or NaN is ignored.
  void Add(double amount);
  double Value() const;

 private:
  template <typename T>
  friend class MetricFamily;
  void AppendSamples(const std::string& name, const std::string& labels, std::string* out) const;

  std::atomic<uint64_t> integral_{0};
  std::atomic<double> fractional_{0.0};
};

// A value that goes up and down.
class Gauge {
 public:
  Gauge() = default;
  Gauge(const Gauge&) = delete;
  Gauge& operator=(const Gauge&) = delete;

  void Set(double value) { value_.store(value, std::memory_order_relaxed); }
  void Increment(double amount = 1.0);
  void Decrement(double amount = 1.0) { Increment(-amount); }
  double Value() const { return value_.load(std::memory_order_relaxed); }

 private:
  template <typename T>
  friend class MetricFamily;
  void AppendSamples(const std::string& name, const std::string& labels, std::string* out) const;

  std::atomic<double> value_{0.0};
};

// A histogram with fixed bucket upper bounds (le semantics: a value v lands in the first
// bucket whose bound is >= v). Buckets are stored per bucket and made cumulative when read.
class Histogram {
 public:
  // `upper_bounds` must be finite and strictly increasing (the registry validates them;
  // here it is only asserted).
  explicit Histogram(std::vector<double> upper_bounds);
  Histogram(const Histogram&) = delete;
  Histogram& operator=(const Histogram&) = delete;

  void Observe(double value);

  struct Snapshot {
    std::vector<double> upper_bounds;         // without +Inf
    std::vector<uint64_t> cumulative_counts;  // one per bound, then the +Inf bucket
    double sum = 0.0;
    uint64_t count = 0;  // == cumulative_counts.back()
  };
  Snapshot Read() const;

 private:
  template <typename T>
  friend class MetricFamily;
  void AppendSamples(const std::string& name, const std::string& labels, std::string* out) const;

  std::vector<double> upper_bounds_;
  std::unique_ptr<std::atomic<uint64_t>[]> bucket_counts_;  // bounds + 1 (+Inf)
  std::atomic<double> sum_{0.0};
};

// What every family has, whatever its metric type; the registry renders through this.
class MetricFamilyBase {
 public:
  virtual ~MetricFamilyBase() = default;
  MetricFamilyBase(const MetricFamilyBase&) = delete;
  MetricFamilyBase& operator=(const MetricFamilyBase&) = delete;

  const std::string& name() const { return name_; }
  const std::string& help() const { return help_; }
  const std::vector<std::string>& label_names() const { return label_names_; }
  // "counter", "gauge" or "histogram", as the TYPE line spells it.
  virtual std::string_view type_name() const = 0;

 protected:
  MetricFamilyBase(std::string name, std::string help, std::vector<std::string> label_names)
      : name_(std::move(name)), help_(std::move(help)), label_names_(std::move(label_names)) {}

 private:
  friend class MetricsRegistry;
  // Appends the HELP/TYPE lines and every child's samples.
  void AppendText(std::string* out) const;
  virtual void AppendSamples(std::string* out) const = 0;

  std::string name_;
  std::string help_;
  std::vector<std::string> label_names_;
};

// One metric family of type T (Counter, Gauge or Histogram) and its labelled children.
template <typename T>
class MetricFamily final : public MetricFamilyBase {
 public:
  using LabelValues = std::initializer_list<std::string_view>;

  // The child for these label values, created on first use. INVALID_ARGUMENT if the
  // number of values differs from the label names or a value is not valid UTF-8. Use
  // this for values that come from outside the program.
  Result<T*> TryWithLabels(LabelValues values);

  // The same for values the program controls (e.g. {"OK", "seam"}). Bad values are a
  // programming error: asserted in debug builds; in release the updates go to a detached
  // child that is never rendered, rather than crashing a server over a metric.
  T& WithLabels(LabelValues values);

  // Stops rendering the child for these values (e.g. a build_info whose model changed).
  // References to it stay valid and writable, but nothing it records is exported; a
  // later WithLabels with the same values starts a fresh child. False if none existed.
  bool Remove(LabelValues values);

  // Number of children currently rendered.
  size_t size() const;

  std::string_view type_name() const override;

 private:
  friend class MetricsRegistry;
  using Factory = std::function<std::unique_ptr<T>()>;

  MetricFamily(std::string name, std::string help, std::vector<std::string> label_names,
               Factory factory);
  void AppendSamples(std::string* out) const override;

  struct Child {
    std::string rendered_labels;  // `a="x",b="y"`, escaped, without braces
    std::unique_ptr<T> metric;
  };
  // Orders stored keys against lookups without building a std::vector<std::string>.
  struct KeyLess {
    using is_transparent = void;
    bool operator()(const std::vector<std::string>& a, const std::vector<std::string>& b) const;
    bool operator()(const std::vector<std::string>& a, const LabelValues& b) const;
    bool operator()(const LabelValues& a, const std::vector<std::string>& b) const;
  };

  Factory factory_;
  mutable std::shared_mutex mu_;
  std::map<std::vector<std::string>, Child, KeyLess> children_;  // guarded by mu_
  std::vector<std::unique_ptr<T>> retired_;                      // guarded by mu_
  std::unique_ptr<T> detached_;  // the sink for WithLabels misuse in release builds
};

// Defined in metrics_registry.cc for exactly these three types.
template <>
std::string_view MetricFamily<Counter>::type_name() const;
template <>
std::string_view MetricFamily<Gauge>::type_name() const;
template <>
std::string_view MetricFamily<Histogram>::type_name() const;
extern template class MetricFamily<Counter>;
extern template class MetricFamily<Gauge>;
extern template class MetricFamily<Histogram>;

using CounterFamily = MetricFamily<Counter>;
using GaugeFamily = MetricFamily<Gauge>;
using HistogramFamily = MetricFamily<Histogram>;

class MetricsRegistry {
 public:
  MetricsRegistry() = default;
  MetricsRegistry(const MetricsRegistry&) = delete;
  MetricsRegistry& operator=(const MetricsRegistry&) = delete;
  ~MetricsRegistry();

  // A family with no label names has exactly one child, created here, so it renders (as
  // 0) from the start; reach it with WithLabels({}).
  Result<CounterFamily*> AddCounter(std::string_view name, std::string_view help,
                                    std::vector<std::string> label_names = {});
  Result<GaugeFamily*> AddGauge(std::string_view name, std::string_view help,
                                std::vector<std::string> label_names = {});
  Result<HistogramFamily*> AddHistogram(std::string_view name, std::string_view help,
                                        std::vector<std::string> label_names,
                                        std::vector<double> upper_bounds);

  // The whole registry in text exposition format 0.0.4, each line ending in '\n'.
  std::string RenderPrometheusText() const;

 private:
  // Validates names, claims the family's sample names, and takes ownership.
  Status Register(std::unique_ptr<MetricFamilyBase> family,
                  const std::vector<std::string>& sample_names);

  mutable std::mutex mu_;
  std::map<std::string, std::unique_ptr<MetricFamilyBase>, std::less<>> families_;
  std::set<std::string, std::less<>> claimed_names_;  // every sample name in use
};

// Validation exposed for callers that build names at run time.
bool IsValidMetricName(std::string_view name);
bool IsValidLabelName(std::string_view name);

}  // namespace seam
