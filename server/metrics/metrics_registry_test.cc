#include "server/metrics/metrics_registry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <thread>
#include <vector>

namespace seam {
namespace {

TEST(MetricsRegistryTest, RendersSmallRegistryExactly) {
  MetricsRegistry registry;
  auto requests =
      registry.AddCounter("app_requests_total", "Requests by code.", {"code", "method"});
  ASSERT_TRUE(requests.ok()) << requests.status().ToString();
  auto temperature = registry.AddGauge("app_temperature_celsius", "Line one\\two\nline two.");
  ASSERT_TRUE(temperature.ok()) << temperature.status().ToString();
  auto latency = registry.AddHistogram("app_latency_seconds", "Latency.", {"method"}, {0.1, 1});
  ASSERT_TRUE(latency.ok()) << latency.status().ToString();

  requests.value()->WithLabels({"OK", "seam"}).Increment(3);
  requests.value()->WithLabels({"INVALID_ARGUMENT", "base\"line\\\n"}).Increment();
  temperature.value()->WithLabels({}).Set(-2.5);
  Histogram& seam = latency.value()->WithLabels({"seam"});
  seam.Observe(0.05);
  seam.Observe(0.1);  // on a bound: "le" means less than or equal
  seam.Observe(0.5);
  seam.Observe(7);

  // Families by name, children by label values, buckets cumulative ending in +Inf.
  const std::string expected =
      "# HELP app_latency_seconds Latency.\n"
      "# TYPE app_latency_seconds histogram\n"
      "app_latency_seconds_bucket{method=\"seam\",le=\"0.1\"} 2\n"
      "app_latency_seconds_bucket{method=\"seam\",le=\"1\"} 3\n"
      "app_latency_seconds_bucket{method=\"seam\",le=\"+Inf\"} 4\n"
      "app_latency_seconds_sum{method=\"seam\"} 7.65\n"
      "app_latency_seconds_count{method=\"seam\"} 4\n"
      "# HELP app_requests_total Requests by code.\n"
      "# TYPE app_requests_total counter\n"
      "app_requests_total{code=\"INVALID_ARGUMENT\",method=\"base\\\"line\\\\\\n\"} 1\n"
      "app_requests_total{code=\"OK\",method=\"seam\"} 3\n"
      "# HELP app_temperature_celsius Line one\\\\two\\nline two.\n"
      "# TYPE app_temperature_celsius gauge\n"
      "app_temperature_celsius -2.5\n";
  EXPECT_EQ(registry.RenderPrometheusText(), expected);
}

TEST(MetricsRegistryTest, UnlabelledFamiliesRenderZeroFromTheStart) {
  MetricsRegistry registry;
  ASSERT_TRUE(registry.AddCounter("c_total", "c").ok());
  ASSERT_TRUE(registry.AddHistogram("h_seconds", "h", {}, {}).ok());
  ASSERT_TRUE(registry.AddGauge("g", "g", {"x"}).ok());  // labelled, no child yet
  EXPECT_EQ(registry.RenderPrometheusText(),
            "# HELP c_total c\n# TYPE c_total counter\nc_total 0\n"
            "# HELP g g\n# TYPE g gauge\n"
            "# HELP h_seconds h\n# TYPE h_seconds histogram\n"
            "h_seconds_bucket{le=\"+Inf\"} 0\nh_seconds_sum 0\nh_seconds_count 0\n");
}

TEST(MetricsRegistryTest, ValuesFormatExactlyAndSpecialValuesSpelledAsPrometheus) {
  MetricsRegistry registry;
  GaugeFamily* gauges = registry.AddGauge("g", "g", {"k"}).value();
  gauges->WithLabels({"a"}).Set(std::numeric_limits<double>::infinity());
  gauges->WithLabels({"b"}).Set(-std::numeric_limits<double>::infinity());
  gauges->WithLabels({"c"}).Set(std::nan(""));
  gauges->WithLabels({"d"}).Set(1e-7);
  gauges->WithLabels({"e"}).Set(0.1 + 0.2);  // shortest round-trip, not 0.3
  CounterFamily* counters = registry.AddCounter("c_total", "c", {"k"}).value();
  counters->WithLabels({"big"}).Increment(uint64_t{1} << 60);  // exact beyond 2^53
  Counter& mixed = counters->WithLabels({"mixed"});
  mixed.Increment(2);
  mixed.Add(0.5);
  EXPECT_EQ(registry.RenderPrometheusText(),
            "# HELP c_total c\n# TYPE c_total counter\n"
            "c_total{k=\"big\"} 1152921504606846976\n"
            "c_total{k=\"mixed\"} 2.5\n"
            "# HELP g g\n# TYPE g gauge\n"
            "g{k=\"a\"} +Inf\ng{k=\"b\"} -Inf\ng{k=\"c\"} NaN\ng{k=\"d\"} 1e-07\n"
            "g{k=\"e\"} 0.30000000000000004\n");
}

TEST(MetricsRegistryTest, FloatsAreSpelledAsGoFormatsThem) {
  // strconv.FormatFloat(v, 'g', -1, 64), as Prometheus' Go client prints values and `le`.
  const std::vector<std::pair<double, std::string>> cases = {
      {0.0, "0"},
      {1.0, "1"},
      {-2.5, "-2.5"},
      {0.0002, "0.0002"},
      {0.0001, "0.0001"},
      {1e-5, "1e-05"},
      {0.00012, "0.00012"},
      {123456, "123456"},
      {100000, "100000"},
      {1e6, "1e+06"},
      {1.5e6, "1.5e+06"},
      {1234567, "1.234567e+06"},
      {30, "30"},
      {1e21, "1e+21"},
      {1e-100, "1e-100"},
      {12.375, "12.375"},
      {-0.05, "-0.05"},
      {5e-324, "5e-324"},
      {1.7976931348623157e308, "1.7976931348623157e+308"},
  };
  for (const auto& [value, expected] : cases) {
    MetricsRegistry registry;
    registry.AddGauge("g", "g").value()->WithLabels({}).Set(value);
    EXPECT_EQ(registry.RenderPrometheusText(), "# HELP g g\n# TYPE g gauge\ng " + expected + "\n")
        << expected;
  }
  MetricsRegistry registry;
  ASSERT_TRUE(registry.AddHistogram("h2", "h", {}, {1e-5, 0.0001, 0.00025, 2.5, 1e6}).ok());
  const std::string text = registry.RenderPrometheusText();
  for (const char* le :
       {"le=\"1e-05\"", "le=\"0.0001\"", "le=\"0.00025\"", "le=\"2.5\"", "le=\"1e+06\""}) {
    EXPECT_NE(text.find(le), std::string::npos) << le;
  }
}

TEST(MetricsRegistryTest, CounterIgnoresNegativeAndNaN) {
  MetricsRegistry registry;
  Counter& c = registry.AddCounter("c_total", "c").value()->WithLabels({});
  c.Add(1.5);
  c.Add(-1.0);
  c.Add(std::nan(""));
  c.Increment();
  EXPECT_DOUBLE_EQ(c.Value(), 2.5);
}

TEST(MetricsRegistryTest, GaugeSetIncrementDecrement) {
  MetricsRegistry registry;
  Gauge& g = registry.AddGauge("g", "g").value()->WithLabels({});
  g.Set(10);
  g.Increment();
  g.Increment(2.5);
  g.Decrement(4);
  EXPECT_DOUBLE_EQ(g.Value(), 9.5);
}

TEST(MetricsRegistryTest, HistogramSnapshotIsCumulativeAndIgnoresNaN) {
  MetricsRegistry registry;
  Histogram& h = registry.AddHistogram("h", "h", {}, {1, 2, 3}).value()->WithLabels({});
  for (const double v : {0.5, 1.5, 1.7, 2.0, 99.0, -4.0}) h.Observe(v);
  h.Observe(std::nan(""));
  const Histogram::Snapshot s = h.Read();
  EXPECT_EQ(s.cumulative_counts, (std::vector<uint64_t>{2, 5, 5, 6}));
  EXPECT_EQ(s.count, 6u);
  EXPECT_DOUBLE_EQ(s.sum, 0.5 + 1.5 + 1.7 + 2.0 + 99.0 - 4.0);
}

TEST(MetricsRegistryTest, ChildrenAreStableAcrossLookupsAndGrowth) {
  MetricsRegistry registry;
  CounterFamily* family = registry.AddCounter("c_total", "c", {"k"}).value();
  Counter* first = &family->WithLabels({"a"});
  for (int i = 0; i < 1000; ++i) family->WithLabels({std::to_string(i)});
  EXPECT_EQ(first, &family->WithLabels({"a"}));
  EXPECT_EQ(family->size(), 1001u);
}

TEST(MetricsRegistryTest, RemoveStopsRenderingButKeepsTheReferenceValid) {
  MetricsRegistry registry;
  GaugeFamily* family = registry.AddGauge("g", "g", {"k"}).value();
  Gauge& old = family->WithLabels({"a"});
  old.Set(1);
  EXPECT_TRUE(family->Remove({"a"}));
  EXPECT_FALSE(family->Remove({"a"}));
  old.Set(5);  // still writable, not exported
  EXPECT_EQ(registry.RenderPrometheusText(), "# HELP g g\n# TYPE g gauge\n");
  Gauge& fresh = family->WithLabels({"a"});
  EXPECT_NE(&fresh, &old);
  EXPECT_DOUBLE_EQ(fresh.Value(), 0.0);
}

TEST(MetricsRegistryTest, TryWithLabelsRejectsWrongArityAndInvalidUtf8) {
  MetricsRegistry registry;
  CounterFamily* family = registry.AddCounter("c_total", "c", {"a", "b"}).value();
  Result<Counter*> short_list = family->TryWithLabels({"x"});
  ASSERT_FALSE(short_list.ok());
  EXPECT_EQ(short_list.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(short_list.status().message().find("c_total"), std::string::npos);
  Result<Counter*> bad_utf8 = family->TryWithLabels({"x", "\xC3\x28"});
  ASSERT_FALSE(bad_utf8.ok());
  EXPECT_NE(bad_utf8.status().message().find("'b'"), std::string::npos);
  EXPECT_FALSE(family->TryWithLabels({"x", "\xED\xA0\x80"}).ok());  // a surrogate
  EXPECT_FALSE(family->TryWithLabels({"x", "\xC0\xAF"}).ok());      // overlong '/'
  EXPECT_FALSE(family->TryWithLabels({"x", "\xE2\x82"}).ok());      // truncated
  EXPECT_TRUE(family->TryWithLabels({"x", "π0.5 \xF0\x9F\xA4\x96"}).ok());
  EXPECT_TRUE(family->TryWithLabels({"", ""}).ok());
  EXPECT_EQ(family->size(), 2u);
}

TEST(MetricsRegistryTest, WithLabelsMisuseIsAssertedOrGoesNowhere) {
  MetricsRegistry registry;
  CounterFamily* family = registry.AddCounter("c_total", "c", {"a"}).value();
#ifdef NDEBUG
  // Release: the updates land in a detached child that never renders.
  family->WithLabels({"x", "y"}).Increment();
  family->WithLabels({}).Increment();
  EXPECT_EQ(family->size(), 0u);
  EXPECT_EQ(registry.RenderPrometheusText(), "# HELP c_total c\n# TYPE c_total counter\n");
#else
  EXPECT_DEATH(family->WithLabels({"x", "y"}), "bad label values");
#endif
}

TEST(MetricsRegistryTest, RejectsBadNamesWithTheNameInTheMessage) {
  MetricsRegistry registry;
  for (const char* bad : {"", "1abc", "a-b", "a b", "ä"}) {
    Result<CounterFamily*> r = registry.AddCounter(bad, "x");
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find("'" + std::string(bad) + "'"), std::string::npos);
  }
  EXPECT_TRUE(registry.AddCounter("ns:sub_total", "colons are legal").ok());
  for (const char* bad : {"__reserved", "1x", "a-b", "a:b", ""}) {
    EXPECT_FALSE(registry.AddGauge("g_ok", "x", {bad}).ok()) << bad;
  }
  EXPECT_FALSE(registry.AddGauge("g_ok", "x", {"a", "a"}).ok());
  EXPECT_FALSE(registry.AddHistogram("h_ok", "x", {"le"}, {1}).ok());
  EXPECT_TRUE(registry.AddGauge("g_ok", "x", {"le", "_x"}).ok());  // "le" is fine off histograms
}

TEST(MetricsRegistryTest, RejectsBadBuckets) {
  MetricsRegistry registry;
  EXPECT_FALSE(registry.AddHistogram("h1", "x", {}, {1, 1}).ok());
  EXPECT_FALSE(registry.AddHistogram("h2", "x", {}, {2, 1}).ok());
  EXPECT_FALSE(registry.AddHistogram("h3", "x", {}, {1, std::nan("")}).ok());
  EXPECT_FALSE(
      registry.AddHistogram("h4", "x", {}, {1, std::numeric_limits<double>::infinity()}).ok());
  EXPECT_TRUE(registry.AddHistogram("h5", "x", {}, {-1, 0, 1}).ok());
}

TEST(MetricsRegistryTest, RejectsDuplicateAndCollidingNames) {
  MetricsRegistry registry;
  ASSERT_TRUE(registry.AddHistogram("lat", "x", {}, {1}).ok());
  for (const char* taken : {"lat", "lat_bucket", "lat_sum", "lat_count"}) {
    Result<GaugeFamily*> r = registry.AddGauge(taken, "x");
    ASSERT_FALSE(r.ok()) << taken;
    EXPECT_EQ(r.status().code(), StatusCode::kAlreadyExists) << taken;
  }
  ASSERT_TRUE(registry.AddCounter("x_count", "x").ok());
  Result<HistogramFamily*> r = registry.AddHistogram("x", "x", {}, {1});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kAlreadyExists);
  EXPECT_NE(r.status().message().find("x_count"), std::string::npos);
  // A failed registration claims nothing.
  EXPECT_TRUE(registry.AddGauge("x_sum", "x").ok());
}

TEST(MetricsRegistryTest, ConcurrentUpdatesGiveExactTotals) {
  MetricsRegistry registry;
  CounterFamily* counters = registry.AddCounter("c_total", "c", {"k"}).value();
  Gauge& gauge = registry.AddGauge("g", "g").value()->WithLabels({});
  HistogramFamily* histograms = registry.AddHistogram("h", "h", {"k"}, {0.5, 1.5}).value();
  Counter& fractional = registry.AddCounter("f_total", "f").value()->WithLabels({});

  constexpr int kThreads = 8;
  constexpr int kIterations = 20000;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      // Half the threads look their children up every time (racing on creation), half
      // resolve them once, as the hot path should.
      Counter& shared = counters->WithLabels({"shared"});
      for (int i = 0; i < kIterations; ++i) {
        if (t % 2 == 0) {
          counters->WithLabels({"shared"}).Increment();
          histograms->WithLabels({"shared"}).Observe(i % 3);
        } else {
          shared.Increment();
          histograms->WithLabels({"shared"}).Observe(i % 3);
        }
        counters->WithLabels({"t" + std::to_string(t)}).Increment(2);
        gauge.Increment();
        gauge.Decrement(0.5);
        fractional.Add(0.25);  // exact in binary, so the total is exact too
        if (i % 1000 == 0) (void)registry.RenderPrometheusText();  // scrape while writing
      }
    });
  }
  for (std::thread& thread : threads) thread.join();

  const uint64_t total = uint64_t{kThreads} * kIterations;
  EXPECT_DOUBLE_EQ(counters->WithLabels({"shared"}).Value(), static_cast<double>(total));
  for (int t = 0; t < kThreads; ++t) {
    EXPECT_DOUBLE_EQ(counters->WithLabels({"t" + std::to_string(t)}).Value(), 2.0 * kIterations);
  }
  EXPECT_DOUBLE_EQ(gauge.Value(), 0.5 * static_cast<double>(total));
  EXPECT_DOUBLE_EQ(fractional.Value(), 0.25 * static_cast<double>(total));
  const Histogram::Snapshot s = histograms->WithLabels({"shared"}).Read();
  EXPECT_EQ(s.count, total);
  // i % 3 cycles 0, 1, 2: buckets le=0.5 gets the 0s, le=1.5 adds the 1s.
  uint64_t zeros = 0, ones = 0, twos = 0;
  for (int i = 0; i < kIterations; ++i) (i % 3 == 0 ? zeros : i % 3 == 1 ? ones : twos)++;
  EXPECT_EQ(s.cumulative_counts,
            (std::vector<uint64_t>{kThreads * zeros, kThreads * (zeros + ones), total}));
  EXPECT_DOUBLE_EQ(s.sum, kThreads * (ones * 1.0 + twos * 2.0));
}

}  // namespace
}  // namespace seam
