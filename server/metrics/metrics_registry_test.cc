#include "server/metrics/metrics_registry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "server/metrics/exposition_format_test_util.h"

namespace seam {
namespace {

TEST(MetricsRegistryTest, RendersSmallRegistryExactly) {
  MetricsRegistry registry;
  auto requests = registry.AddCounter("app_requests_total", "Requests by code.", {"code", "method"});
  ASSERT_TRUE(requests.ok()) << requests.status().ToString();
  auto temperature = registry.AddGauge("app_temperature_celsius", "Temperature.");
  ASSERT_TRUE(temperature.ok()) << temperature.status().ToString();
  auto latency = registry.AddHistogram("app_latency_seconds", "Latency.", {"method"}, {0.1, 1});
  ASSERT_TRUE(latency.ok()) << latency.status().ToString();

  requests.value()->WithLabels({"OK", "seam"}).value()->Increment(3);
  requests.value()->WithLabels({"INVALID_ARGUMENT", "base\"line\\\n"}).value()->Increment();
  temperature.value()->WithLabels({}).value()->Set(-2.5);
  prometheus::Histogram* seam = latency.value()->WithLabels({"seam"}).value();
  seam->Observe(0.05);
  seam->Observe(0.1);  // on a bound: "le" means less than or equal
  seam->Observe(0.5);
  seam->Observe(7);

  // Families by name, children by label values, histograms as TextSerializer writes them:
  // _count, _sum, then cumulative buckets ending in +Inf.
  const std::string expected =
      "# HELP app_latency_seconds Latency.\n"
      "# TYPE app_latency_seconds histogram\n"
      "app_latency_seconds_count{method=\"seam\"} 4\n"
      "app_latency_seconds_sum{method=\"seam\"} 7.65\n"
      "app_latency_seconds_bucket{method=\"seam\",le=\"0.1\"} 2\n"
      "app_latency_seconds_bucket{method=\"seam\",le=\"1\"} 3\n"
      "app_latency_seconds_bucket{method=\"seam\",le=\"+Inf\"} 4\n"
      "# HELP app_requests_total Requests by code.\n"
      "# TYPE app_requests_total counter\n"
      "app_requests_total{code=\"INVALID_ARGUMENT\",method=\"base\\\"line\\\\\\n\"} 1\n"
      "app_requests_total{code=\"OK\",method=\"seam\"} 3\n"
      "# HELP app_temperature_celsius Temperature.\n"
      "# TYPE app_temperature_celsius gauge\n"
      "app_temperature_celsius -2.5\n";
  const std::string text = registry.RenderPrometheusText();
  EXPECT_EQ(text, expected);
  std::string error;
  EXPECT_TRUE(metrics_test::ParseExposition(text, &error).has_value()) << error;
}

TEST(MetricsRegistryTest, LabelsKeepTheirDeclaredOrderAndChildrenSortByValue) {
  MetricsRegistry registry;
  GaugeFamily* family = registry.AddGauge("g", "g", {"zeta", "alpha"}).value();
  family->WithLabels({"b", "1"}).value()->Set(1);
  family->WithLabels({"a", "2"}).value()->Set(2);
  family->WithLabels({"b", "0"}).value()->Set(3);
  EXPECT_EQ(registry.RenderPrometheusText(),
            "# HELP g g\n# TYPE g gauge\n"
            "g{zeta=\"a\",alpha=\"2\"} 2\n"
            "g{zeta=\"b\",alpha=\"0\"} 3\n"
            "g{zeta=\"b\",alpha=\"1\"} 1\n");
}

TEST(MetricsRegistryTest, UnlabelledFamiliesRenderZeroFromTheStartAndEmptyOnesTheirHeader) {
  MetricsRegistry registry;
  ASSERT_TRUE(registry.AddCounter("c_total", "c").ok());
  ASSERT_TRUE(registry.AddHistogram("h_seconds", "h", {}, {}).ok());
  ASSERT_TRUE(registry.AddGauge("g", "g", {"x"}).ok());  // labelled, no child yet
  EXPECT_EQ(registry.RenderPrometheusText(),
            "# HELP c_total c\n# TYPE c_total counter\nc_total 0\n"
            "# HELP g g\n# TYPE g gauge\n"
            "# HELP h_seconds h\n# TYPE h_seconds histogram\n"
            "h_seconds_count 0\nh_seconds_sum 0\nh_seconds_bucket{le=\"+Inf\"} 0\n");
}

TEST(MetricsRegistryTest, NumbersAndBucketBoundsPrintAsTextSerializerDoes) {
  // std::ostream at precision 16; for bucket bounds like ours that is also how Go's
  // strconv.FormatFloat(v, 'g', -1, 64) spells them, so `le` series match other clients'.
  const std::vector<std::pair<double, std::string>> cases = {
      {0.0, "0"},
      {-2.5, "-2.5"},
      {0.0001, "0.0001"},
      {1e-5, "1e-05"},
      {30, "30"},
      {1234567, "1234567"},
      {std::numeric_limits<double>::infinity(), "+Inf"},
      {-std::numeric_limits<double>::infinity(), "-Inf"},
  };
  for (const auto& [value, spelled] : cases) {
    MetricsRegistry registry;
    registry.AddGauge("g", "g").value()->WithLabels({}).value()->Set(value);
    EXPECT_EQ(registry.RenderPrometheusText(), "# HELP g g\n# TYPE g gauge\ng " + spelled + "\n") << spelled;
  }
  MetricsRegistry registry;
  ASSERT_TRUE(registry.AddHistogram("h", "h", {}, {1e-5, 0.0001, 0.00025, 2.5, 256}).ok());
  const std::string text = registry.RenderPrometheusText();
  for (const char* le : {"le=\"1e-05\"", "le=\"0.0001\"", "le=\"0.00025\"", "le=\"2.5\"", "le=\"256\""}) {
    EXPECT_NE(text.find(le), std::string::npos) << le << "\n" << text;
  }
}

TEST(MetricsRegistryTest, ChildrenAreStableUntilRemovedAndArityIsChecked) {
  MetricsRegistry registry;
  GaugeFamily* family = registry.AddGauge("g", "g", {"k"}).value();
  prometheus::Gauge* first = family->WithLabels({"a"}).value();
  first->Set(1);
  for (int i = 0; i < 1000; ++i) ASSERT_TRUE(family->WithLabels({std::to_string(i)}).ok());
  EXPECT_EQ(family->WithLabels({"a"}).value(), first);

  family->Remove(first);  // destroyed; no longer rendered
  EXPECT_EQ(registry.RenderPrometheusText().find("g{k=\"a\"}"), std::string::npos);
  EXPECT_DOUBLE_EQ(family->WithLabels({"a"}).value()->Value(), 0.0);  // a fresh child

  const Result<prometheus::Gauge*> wrong = family->WithLabels({"a", "b"});
  ASSERT_FALSE(wrong.ok());
  EXPECT_EQ(wrong.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(wrong.status().message().find("'g'"), std::string::npos) << wrong.status().ToString();
  EXPECT_FALSE(family->WithLabels({}).ok());
}

TEST(MetricsRegistryTest, RejectsBadNamesAndHelpWithTheNameInTheMessage) {
  MetricsRegistry registry;
  for (const char* bad : {"", "1abc", "a-b", "a b", "\xC3\xA4", "__reserved"}) {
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
  EXPECT_FALSE(registry.AddGauge("g_ok", "two\nlines").ok());
  EXPECT_FALSE(registry.AddGauge("g_ok", "back\\slash").ok());
  EXPECT_TRUE(registry.AddGauge("g_ok", "x", {"le", "_x"}).ok());  // "le" is fine off histograms
}

TEST(MetricsRegistryTest, RejectsBadBuckets) {
  MetricsRegistry registry;
  EXPECT_FALSE(registry.AddHistogram("h1", "x", {}, {1, 1}).ok());
  EXPECT_FALSE(registry.AddHistogram("h2", "x", {}, {2, 1}).ok());
  EXPECT_FALSE(registry.AddHistogram("h3", "x", {}, {1, std::nan("")}).ok());
  EXPECT_FALSE(registry.AddHistogram("h4", "x", {}, {1, std::numeric_limits<double>::infinity()}).ok());
  EXPECT_TRUE(registry.AddHistogram("h5", "x", {}, {-1, 0, 1}).ok());
  EXPECT_TRUE(registry.AddHistogram("h1", "x", {}, {1, 2}).ok());  // a failed registration claims nothing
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
  EXPECT_TRUE(registry.AddGauge("x_sum", "x").ok());  // a failed registration claims nothing
}

TEST(MetricsRegistryTest, ConcurrentUpdatesAndScrapesGiveExactTotals) {
  MetricsRegistry registry;
  CounterFamily* counters = registry.AddCounter("c_total", "c", {"k"}).value();
  prometheus::Gauge* gauge = registry.AddGauge("g", "g").value()->WithLabels({}).value();
  HistogramFamily* histograms = registry.AddHistogram("h", "h", {"k"}, {0.5, 1.5}).value();

  constexpr int kThreads = 8;
  constexpr int kIterations = 20000;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      // Half the threads look their children up every time (racing on creation), half
      // resolve them once, as the hot path should.
      prometheus::Counter* shared = counters->WithLabels({"shared"}).value();
      prometheus::Histogram* histogram = histograms->WithLabels({"shared"}).value();
      for (int i = 0; i < kIterations; ++i) {
        if (t % 2 == 0) {
          counters->WithLabels({"shared"}).value()->Increment();
          histograms->WithLabels({"shared"}).value()->Observe(i % 3);
        } else {
          shared->Increment();
          histogram->Observe(i % 3);
        }
        counters->WithLabels({"t" + std::to_string(t)}).value()->Increment(2);
        gauge->Increment();
        gauge->Decrement(0.5);
        if (i % 1000 == 0) (void)registry.RenderPrometheusText();  // scrape while writing
      }
    });
  }
  for (std::thread& thread : threads) thread.join();

  const double total = double{kThreads} * kIterations;
  std::string error;
  const auto p = metrics_test::ParseExposition(registry.RenderPrometheusText(), &error);
  ASSERT_TRUE(p.has_value()) << error;
  EXPECT_EQ(p->Value("c_total", {{"k", "shared"}}), total);
  for (int t = 0; t < kThreads; ++t)
    EXPECT_EQ(p->Value("c_total", {{"k", "t" + std::to_string(t)}}), 2.0 * kIterations);
  EXPECT_EQ(p->Value("g"), 0.5 * total);
  EXPECT_EQ(p->Value("h_count", {{"k", "shared"}}), total);
  // i % 3 cycles 0, 1, 2: bucket le=0.5 gets the 0s, le=1.5 adds the 1s.
  double zeros = 0, ones = 0, twos = 0;
  for (int i = 0; i < kIterations; ++i) (i % 3 == 0 ? zeros : i % 3 == 1 ? ones : twos) += 1;
  EXPECT_EQ(p->Value("h_bucket", {{"k", "shared"}, {"le", "0.5"}}), kThreads * zeros);
  EXPECT_EQ(p->Value("h_bucket", {{"k", "shared"}, {"le", "1.5"}}), kThreads * (zeros + ones));
  EXPECT_EQ(p->Value("h_sum", {{"k", "shared"}}), kThreads * (ones * 1.0 + twos * 2.0));
}

}  // namespace
}  // namespace seam
