#include "server/metrics/server_metrics.h"

#include <gtest/gtest.h>

#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "server/metrics/exposition_format_test_util.h"

namespace seam {
namespace {

using metrics_test::ParsedExposition;
using metrics_test::ParseExposition;

std::unique_ptr<ServerMetrics> Make(ServerMetricsOptions options = {}) {
  auto created = ServerMetrics::Create(std::move(options));
  EXPECT_TRUE(created.ok()) << created.status().ToString();
  return created.ok() ? std::move(created).value() : nullptr;
}

ServerMetricsOptions Build(std::string version, std::string model) {
  ServerMetricsOptions options;
  options.version = std::move(version);
  options.model = std::move(model);
  return options;
}

ParsedExposition Parse(const ServerMetrics& metrics) {
  std::string error;
  const std::string text = metrics.RenderPrometheusText();
  auto parsed = ParseExposition(text, &error);
  EXPECT_TRUE(parsed.has_value()) << error << "\n" << text;
  return parsed.value_or(ParsedExposition{});
}

TEST(ServerMetricsTest, DeclaresEveryFamilyWithItsType) {
  auto metrics = Make(Build("1.2.3", "pi05-small"));
  const ParsedExposition p = Parse(*metrics);
  std::map<std::string, std::string> expected = {
      {"seam_requests_total", "counter"},        {"seam_queue_seconds", "histogram"},
      {"seam_preprocess_seconds", "histogram"},  {"seam_prefix_seconds", "histogram"},
      {"seam_denoise_seconds", "histogram"},     {"seam_request_seconds", "histogram"},
      {"seam_active_sessions", "gauge"},         {"seam_queue_depth", "gauge"},
      {"seam_inflight_requests", "gauge"},       {"seam_build_info", "gauge"},
      {"seam_joins_total", "counter"},           {"seam_join_boundary_jerk_mean", "gauge"},
      {"seam_join_discontinuity_mean", "gauge"}, {"seam_join_boundary_jerk", "histogram"},
      {"seam_join_discontinuity", "histogram"},  {"seam_batch_size", "histogram"},
  };
  // The openpi endpoint's.
  expected.insert({{"seam_protocol_requests_total", "counter"}, {"seam_openpi_connections", "gauge"}});
  EXPECT_EQ(p.types, expected);
  EXPECT_EQ(p.Value("seam_build_info", {{"version", "1.2.3"}, {"model", "pi05-small"}}), 1.0);
  EXPECT_EQ(p.Value("seam_active_sessions"), 0.0);
}

TEST(ServerMetricsTest, BatchSizesAreCountedPerBatch) {
  auto metrics = Make(Build("1", "m"));
  metrics->RecordBatch(1);
  metrics->RecordBatch(3);
  metrics->RecordBatch(8);
  metrics->RecordBatch(0);  // not a batch
  const ParsedExposition p = Parse(*metrics);
  EXPECT_EQ(p.Value("seam_batch_size_count"), 3.0);
  EXPECT_EQ(p.Value("seam_batch_size_sum"), 12.0);
  EXPECT_EQ(p.Value("seam_batch_size_bucket", {{"le", "2"}}), 1.0);
  EXPECT_EQ(p.Value("seam_batch_size_bucket", {{"le", "4"}}), 2.0);
  EXPECT_EQ(p.Value("seam_batch_size_bucket", {{"le", "8"}}), 3.0);
}

TEST(ServerMetricsTest, LatencyBucketsSpan100MicrosecondsTo30Seconds) {
  const std::vector<double> b = LatencyBucketsSeconds();
  ASSERT_FALSE(b.empty());
  EXPECT_DOUBLE_EQ(b.front(), 1e-4);
  EXPECT_DOUBLE_EQ(b.back(), 30.0);
  for (size_t i = 1; i < b.size(); ++i) {
    // Log-spaced: every step a factor between 1.5 and 2.5.
    EXPECT_GE(b[i] / b[i - 1], 1.5 - 1e-12);
    EXPECT_LE(b[i] / b[i - 1], 2.5 + 1e-12);
  }
}

TEST(ServerMetricsTest, RecordRequestCountsCodesAndObservesStagesThatRan) {
  auto metrics = Make();
  RequestTimings ok;
  ok.queue_us = 250;        // 0.0002 < 0.00025 <= 0.0005
  ok.preprocess_us = 1000;  // exactly on the 1 ms bound, which is "<="
  ok.prefix_us = 40000;
  ok.denoise_us = 12000;
  ok.total_us = 53250;
  metrics->RecordRequest("OK", "seam", ok);
  metrics->RecordRequest(StatusCode::kOk, "seam", ok);
  RequestTimings refused;  // refused in preprocessing: only queue and total ran
  refused.queue_us = 10;
  refused.preprocess_us = 300;
  refused.total_us = 400;
  metrics->RecordRequest("INVALID_ARGUMENT", "baseline", refused);

  const ParsedExposition p = Parse(*metrics);
  EXPECT_EQ(p.Value("seam_requests_total", {{"code", "OK"}, {"method", "seam"}}), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", {{"code", "INVALID_ARGUMENT"}, {"method", "baseline"}}),
            1.0);
  EXPECT_EQ(p.Value("seam_preprocess_seconds_bucket", {{"method", "seam"}, {"le", "0.0005"}}), 0.0);
  EXPECT_EQ(p.Value("seam_preprocess_seconds_bucket", {{"method", "seam"}, {"le", "0.001"}}), 2.0);
  EXPECT_EQ(p.Value("seam_queue_seconds_bucket", {{"method", "seam"}, {"le", "0.0002"}}), 0.0);
  EXPECT_EQ(p.Value("seam_queue_seconds_bucket", {{"method", "seam"}, {"le", "0.0005"}}), 2.0);
  EXPECT_DOUBLE_EQ(p.Value("seam_denoise_seconds_sum", {{"method", "seam"}}).value_or(-1), 0.024);
  EXPECT_EQ(p.Value("seam_request_seconds_count", {{"method", "seam"}}), 2.0);
  // The refused request never reached the prefix or the denoiser.
  EXPECT_EQ(p.Value("seam_prefix_seconds_count", {{"method", "baseline"}}), 0.0);
  EXPECT_EQ(p.Value("seam_denoise_seconds_count", {{"method", "baseline"}}), 0.0);
  EXPECT_EQ(p.Value("seam_preprocess_seconds_count", {{"method", "baseline"}}), 1.0);
  EXPECT_EQ(p.Value("seam_request_seconds_count", {{"method", "baseline"}}), 1.0);
}

TEST(ServerMetricsTest, ProtocolRequestsAreCountedByTransportAndCode) {
  auto metrics = Make();
  metrics->RecordProtocolRequest("grpc", StatusCode::kOk);
  metrics->RecordProtocolRequest("openpi", StatusCode::kOk);
  metrics->RecordProtocolRequest("openpi", StatusCode::kOk);
  metrics->RecordProtocolRequest("openpi", StatusCode::kInvalidArgument);
  // A transport this build does not know, and a code out of range, stay bounded.
  metrics->RecordProtocolRequest("carrier-pigeon", static_cast<StatusCode>(99));
  metrics->SetOpenpiConnections(3);
  const ParsedExposition p = Parse(*metrics);
  EXPECT_EQ(p.Value("seam_protocol_requests_total", {{"protocol", "grpc"}, {"code", "OK"}}), 1.0);
  EXPECT_EQ(p.Value("seam_protocol_requests_total", {{"protocol", "openpi"}, {"code", "OK"}}), 2.0);
  EXPECT_EQ(p.Value("seam_protocol_requests_total", {{"protocol", "openpi"}, {"code", "INVALID_ARGUMENT"}}), 1.0);
  EXPECT_EQ(p.Value("seam_protocol_requests_total", {{"protocol", "other"}, {"code", "UNKNOWN"}}), 1.0);
  EXPECT_EQ(p.Value("seam_openpi_connections", {}), 3.0);
}

TEST(ServerMetricsTest, LabelValuesFromClientsStayBounded) {
  ServerMetricsOptions options;
  options.max_methods = 2;
  auto metrics = Make(options);
  const RequestTimings none;
  metrics->RecordRequest("OK", "baseline", none);
  metrics->RecordRequest("OK", "seam", none);
  metrics->RecordRequest("OK", "rtc", none);     // over the cap
  metrics->RecordRequest("OK", "bid", none);     // over the cap
  metrics->RecordRequest("OK", "", none);        // does not count toward the cap
  metrics->RecordRequest("OK", "a\"b\n", none);  // not a token
  metrics->RecordRequest("NOT_A_CODE", "seam", none);
  metrics->RecordRequest("OK", "baseline", none);  // seen before the cap: itself

  const ParsedExposition p = Parse(*metrics);
  EXPECT_EQ(p.Value("seam_requests_total", {{"code", "OK"}, {"method", "baseline"}}), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", {{"code", "OK"}, {"method", "seam"}}), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", {{"code", "OK"}, {"method", "other"}}), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", {{"code", "OK"}, {"method", "unknown"}}), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", {{"code", "OK"}, {"method", "invalid"}}), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", {{"code", "UNKNOWN"}, {"method", "seam"}}), 1.0);
  EXPECT_FALSE(p.Value("seam_requests_total", {{"code", "OK"}, {"method", "rtc"}}).has_value());
}

TEST(ServerMetricsTest, GaugesAndInflightGuard) {
  auto metrics = Make();
  metrics->SetActiveSessions(3);
  metrics->SetQueueDepth(7);
  {
    ServerMetrics::InflightRequest a = metrics->TrackInflight();
    ServerMetrics::InflightRequest b = metrics->TrackInflight();
    EXPECT_EQ(Parse(*metrics).Value("seam_inflight_requests"), 2.0);
    ServerMetrics::InflightRequest moved = std::move(a);  // still one count, not two
    EXPECT_EQ(Parse(*metrics).Value("seam_inflight_requests"), 2.0);
    b.Finish();
    b.Finish();
    EXPECT_EQ(Parse(*metrics).Value("seam_inflight_requests"), 1.0);
  }
  const ParsedExposition p = Parse(*metrics);
  EXPECT_EQ(p.Value("seam_inflight_requests"), 0.0);
  EXPECT_EQ(p.Value("seam_active_sessions"), 3.0);
  EXPECT_EQ(p.Value("seam_queue_depth"), 7.0);
}

TEST(ServerMetricsTest, SetBuildInfoReplacesTheSeries) {
  auto metrics = Make(Build("0.1.0", ""));
  metrics->SetBuildInfo("", "pi05-small");
  const ParsedExposition p = Parse(*metrics);
  int build_lines = 0;
  for (const auto& s : p.samples) build_lines += s.name == "seam_build_info";
  EXPECT_EQ(build_lines, 1);
  EXPECT_EQ(p.Value("seam_build_info", {{"version", "0.1.0"}, {"model", "pi05-small"}}), 1.0);
}

TEST(ServerMetricsTest, DefaultVersionIsTheProjectVersion) {
  auto metrics = Make(Build("", "m"));
  // The test target gets the same PROJECT_VERSION definition as the library.
  EXPECT_EQ(
      Parse(*metrics).Value("seam_build_info", {{"version", SEAM_SERVER_VERSION}, {"model", "m"}}),
      1.0);
}

TEST(ServerMetricsTest, RecordJoinFeedsSmoothnessTelemetry) {
  auto metrics = Make();
  const float previous[] = {0.0f};
  const float head[] = {1.0f, 1.0f};
  const Result<JoinSample> join = metrics->RecordJoin("seam", previous, head, 1);
  ASSERT_TRUE(join.ok()) << join.status().ToString();
  EXPECT_DOUBLE_EQ(join->boundary_jerk, 1.0);
  const ParsedExposition p = Parse(*metrics);
  EXPECT_EQ(p.Value("seam_joins_total", {{"method", "seam"}}), 1.0);
  EXPECT_EQ(p.Value("seam_join_boundary_jerk_mean", {{"method", "seam"}}), 1.0);
  EXPECT_EQ(p.Value("seam_join_discontinuity_mean", {{"method", "seam"}}), 1.0);
  EXPECT_FALSE(metrics->RecordJoin("seam", previous, head, 0).ok());
}

TEST(ServerMetricsTest, ConcurrentRequestsGiveExactCounts) {
  auto metrics = Make();
  constexpr int kThreads = 4;
  constexpr int kRequests = 5000;
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      RequestTimings timings;
      timings.total_us = 1000;
      const char* method = t % 2 == 0 ? "seam" : "baseline";
      for (int i = 0; i < kRequests; ++i) {
        ServerMetrics::InflightRequest inflight = metrics->TrackInflight();
        metrics->RecordRequest(i % 10 == 0 ? "DEADLINE_EXCEEDED" : "OK", method, timings);
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  const ParsedExposition p = Parse(*metrics);
  for (const char* method : {"seam", "baseline"}) {
    EXPECT_EQ(p.Value("seam_requests_total", {{"code", "OK"}, {"method", method}}),
              2.0 * kRequests * 9 / 10);
    EXPECT_EQ(p.Value("seam_requests_total", {{"code", "DEADLINE_EXCEEDED"}, {"method", method}}),
              2.0 * kRequests / 10);
    EXPECT_EQ(p.Value("seam_request_seconds_count", {{"method", method}}), 2.0 * kRequests);
  }
  EXPECT_EQ(p.Value("seam_inflight_requests"), 0.0);
}

}  // namespace
}  // namespace seam
