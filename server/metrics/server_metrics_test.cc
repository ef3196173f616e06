#include "server/metrics/server_metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <optional>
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

using Labels = std::map<std::string, std::string>;

// The labels of a request counter's series; requests recorded without a model or version
// have "unknown" for both.
Labels Req(std::string code, std::string method, std::string model = "unknown", std::string version = "unknown") {
  return {{"code", std::move(code)},
          {"method", std::move(method)},
          {"model", std::move(model)},
          {"version", std::move(version)}};
}

// The labels of a latency histogram's series (plus `le` for a bucket when given).
Labels Lat(std::string method, std::string le = "", std::string model = "unknown", std::string version = "unknown") {
  Labels labels = {{"method", std::move(method)}, {"model", std::move(model)}, {"version", std::move(version)}};
  if (!le.empty()) labels.emplace("le", std::move(le));
  return labels;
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
  // The model repository's.
  expected.insert({"seam_model_version_state", "gauge"});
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
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam")), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("INVALID_ARGUMENT", "baseline")), 1.0);
  EXPECT_EQ(p.Value("seam_preprocess_seconds_bucket", Lat("seam", "0.0005")), 0.0);
  EXPECT_EQ(p.Value("seam_preprocess_seconds_bucket", Lat("seam", "0.001")), 2.0);
  EXPECT_EQ(p.Value("seam_queue_seconds_bucket", Lat("seam", "0.0002")), 0.0);
  EXPECT_EQ(p.Value("seam_queue_seconds_bucket", Lat("seam", "0.0005")), 2.0);
  EXPECT_DOUBLE_EQ(p.Value("seam_denoise_seconds_sum", Lat("seam")).value_or(-1), 0.024);
  EXPECT_EQ(p.Value("seam_request_seconds_count", Lat("seam")), 2.0);
  // The refused request never reached the prefix or the denoiser.
  EXPECT_EQ(p.Value("seam_prefix_seconds_count", Lat("baseline")), 0.0);
  EXPECT_EQ(p.Value("seam_denoise_seconds_count", Lat("baseline")), 0.0);
  EXPECT_EQ(p.Value("seam_preprocess_seconds_count", Lat("baseline")), 1.0);
  EXPECT_EQ(p.Value("seam_request_seconds_count", Lat("baseline")), 1.0);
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
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "baseline")), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam")), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "other")), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "unknown")), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "invalid")), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("UNKNOWN", "seam")), 1.0);
  EXPECT_FALSE(p.Value("seam_requests_total", Req("OK", "rtc")).has_value());
}

TEST(ServerMetricsTest, RequestsCarryTheModelAndVersionThatAnswered) {
  auto metrics = Make();
  RequestTimings timings;
  timings.queue_us = 100;
  timings.preprocess_us = 200;
  timings.prefix_us = 300;
  timings.denoise_us = 400;
  timings.total_us = 1000;
  metrics->RecordRequest(StatusCode::kOk, "seam", timings, "bifurcation", 12);
  metrics->RecordRequest("OK", "seam", timings, "bifurcation", 13);
  metrics->RecordRequest("OK", "seam", timings, "bifurcation", 13);

  // The exact text, labels in declared order (then `le`).
  const std::string text = metrics->RenderPrometheusText();
  for (const char* line : {
           "seam_requests_total{code=\"OK\",method=\"seam\",model=\"bifurcation\",version=\"12\"} 1\n",
           "seam_requests_total{code=\"OK\",method=\"seam\",model=\"bifurcation\",version=\"13\"} 2\n",
           "seam_request_seconds_count{method=\"seam\",model=\"bifurcation\",version=\"12\"} 1\n",
           "seam_denoise_seconds_bucket{method=\"seam\",model=\"bifurcation\",version=\"13\",le=\"0.0005\"} 2\n",
       }) {
    EXPECT_NE(text.find(line), std::string::npos) << line << "\n" << text;
  }

  const ParsedExposition p = Parse(*metrics);
  // Every latency family has the (method, model, version) series, and only the labels
  // that were recorded.
  for (const char* family : {"seam_queue_seconds", "seam_preprocess_seconds", "seam_prefix_seconds",
                             "seam_denoise_seconds", "seam_request_seconds"}) {
    EXPECT_EQ(p.Value(std::string(family) + "_count", Lat("seam", "", "bifurcation", "12")), 1.0) << family;
    EXPECT_EQ(p.Value(std::string(family) + "_count", Lat("seam", "", "bifurcation", "13")), 2.0) << family;
    EXPECT_FALSE(p.Value(std::string(family) + "_count", Lat("seam")).has_value()) << family;
  }
  EXPECT_DOUBLE_EQ(p.Value("seam_prefix_seconds_sum", Lat("seam", "", "bifurcation", "13")).value_or(-1), 0.0006);
  EXPECT_EQ(p.Value("seam_preprocess_seconds_bucket", Lat("seam", "0.0001", "bifurcation", "12")), 0.0);
  EXPECT_EQ(p.Value("seam_preprocess_seconds_bucket", Lat("seam", "0.0002", "bifurcation", "12")), 1.0);
  // By method alone is the sum over models and versions.
  double seam_ok = 0;
  for (const auto& sample : p.samples) {
    if (sample.name == "seam_requests_total" && sample.labels.at("method") == "seam") seam_ok += sample.value;
  }
  EXPECT_EQ(seam_ok, 3.0);
}

TEST(ServerMetricsTest, ModelAndVersionDefaultToUnknown) {
  auto metrics = Make();
  const RequestTimings none;
  metrics->RecordRequest("OK", "seam", none);                     // the defaults
  metrics->RecordRequest("OK", "seam", none, "", 0);              // the same, spelled out
  metrics->RecordRequest("OK", "seam", none, "bifurcation");      // no version resolved
  metrics->RecordRequest("OK", "seam", none, "bifurcation", -3);  // nonsense: no version either
  metrics->RecordRequest("OK", "seam", none, "", 7);              // a version without a model
  const ParsedExposition p = Parse(*metrics);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam")), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "bifurcation", "unknown")), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "unknown", "7")), 1.0);
  EXPECT_EQ(p.Value("seam_request_seconds_count", Lat("seam")), 0.0);  // the series, with no stage run
}

TEST(ServerMetricsTest, ModelLabelsStayBounded) {
  ServerMetricsOptions options;
  options.max_models = 2;
  auto metrics = Make(options);
  RequestTimings timings;
  timings.total_us = 1000;
  metrics->RecordRequest("OK", "seam", timings, "bifurcation", 1);
  metrics->RecordRequest("OK", "seam", timings, "pi05-libero", 1);
  metrics->RecordRequest("OK", "seam", timings, "third", 1);   // over the cap
  metrics->RecordRequest("OK", "seam", timings, "fourth", 1);  // over the cap
  metrics->RecordRequest("OK", "seam", timings, "other", 1);   // asked for as such: not counted
  metrics->RecordRequest("OK", "seam", timings, "bad model\n", 1);
  metrics->RecordRequest("OK", "seam", timings, std::string(65, 'm'), 1);
  metrics->RecordRequest("OK", "seam", timings, "bifurcation", 1);  // seen before the cap: itself
  const ParsedExposition p = Parse(*metrics);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "bifurcation", "1")), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "pi05-libero", "1")), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "other", "1")), 3.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "invalid", "1")), 2.0);
  EXPECT_EQ(p.Value("seam_request_seconds_count", Lat("seam", "", "other", "1")), 3.0);
  EXPECT_FALSE(p.Value("seam_requests_total", Req("OK", "seam", "third", "1")).has_value());

  // The reserved values asked for as such take no slot.
  ServerMetricsOptions one;
  one.max_models = 1;
  auto single = Make(one);
  for (const char* reserved : {"other", "unknown", "invalid"})
    single->RecordRequest("OK", "seam", timings, reserved, 1);
  single->RecordRequest("OK", "seam", timings, "bifurcation", 1);
  EXPECT_EQ(Parse(*single).Value("seam_requests_total", Req("OK", "seam", "bifurcation", "1")), 1.0);

  // A 64-byte token is still a name.
  auto roomy = Make();
  roomy->RecordRequest("OK", "seam", timings, std::string(64, 'm'), 1);
  EXPECT_EQ(Parse(*roomy).Value("seam_requests_total", Req("OK", "seam", std::string(64, 'm'), "1")), 1.0);
}

TEST(ServerMetricsTest, VersionLabelsStayBoundedPerModel) {
  ServerMetricsOptions options;
  options.max_models = 2;
  options.max_versions_per_model = 2;
  auto metrics = Make(options);
  const RequestTimings none;
  for (const int64_t version : {12, 13, 14, 15, 12}) metrics->RecordRequest("OK", "seam", none, "bifurcation", version);
  metrics->RecordRequest("OK", "seam", none, "bifurcation", 0);  // "unknown" takes no slot
  // Another model has its own allowance.
  for (const int64_t version : {14, 15}) metrics->RecordRequest("OK", "seam", none, "pi05-libero", version);
  // Models over their cap share the "other" model's allowance.
  metrics->RecordRequest("OK", "seam", none, "m3", 1);
  metrics->RecordRequest("OK", "seam", none, "m4", 2);
  metrics->RecordRequest("OK", "seam", none, "m5", 3);
  const ParsedExposition p = Parse(*metrics);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "bifurcation", "12")), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "bifurcation", "13")), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "bifurcation", "other")), 2.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "bifurcation", "unknown")), 1.0);
  EXPECT_FALSE(p.Value("seam_requests_total", Req("OK", "seam", "bifurcation", "14")).has_value());
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "pi05-libero", "14")), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "pi05-libero", "15")), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "other", "1")), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "other", "2")), 1.0);
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "other", "other")), 1.0);
  EXPECT_EQ(p.Value("seam_denoise_seconds_count", Lat("seam", "", "bifurcation", "other")), 0.0);
}

TEST(ServerMetricsTest, CapsMustBePositive) {
  for (const auto set :
       {+[](ServerMetricsOptions& o) { o.max_methods = 0; }, +[](ServerMetricsOptions& o) { o.max_models = 0; },
        +[](ServerMetricsOptions& o) { o.max_versions_per_model = -1; }}) {
    ServerMetricsOptions options;
    set(options);
    const auto created = ServerMetrics::Create(options);
    ASSERT_FALSE(created.ok());
    EXPECT_EQ(created.status().code(), StatusCode::kInvalidArgument);
  }
}

// The state series of one (model, version): state -> value.
std::map<std::string, double> States(const ParsedExposition& p, const std::string& model, const std::string& version) {
  std::map<std::string, double> states;
  for (const auto& s : p.samples) {
    if (s.name != "seam_model_version_state") continue;
    EXPECT_EQ(s.labels.size(), 3u);
    if (s.labels.at("model") == model && s.labels.at("version") == version) states[s.labels.at("state")] = s.value;
  }
  return states;
}

std::map<std::string, double> OneStateAt1(const std::string& state) {
  std::map<std::string, double> states = {{"loading", 0}, {"ready", 0}, {"failed", 0}, {"unloading", 0}};
  states.at(state) = 1;
  return states;
}

TEST(ServerMetricsTest, ModelVersionStateHasOneSeriesAt1) {
  auto metrics = Make();
  EXPECT_TRUE(States(Parse(*metrics), "bifurcation", "12").empty());
  metrics->SetModelVersionState("bifurcation", 12, "loading");
  EXPECT_EQ(States(Parse(*metrics), "bifurcation", "12"), OneStateAt1("loading"));
  metrics->SetModelVersionState("bifurcation", 13, "loading");
  metrics->SetModelVersionState("bifurcation", 12, "ready");
  EXPECT_EQ(States(Parse(*metrics), "bifurcation", "12"), OneStateAt1("ready"));
  EXPECT_EQ(States(Parse(*metrics), "bifurcation", "13"), OneStateAt1("loading"));  // its own
  metrics->SetModelVersionState("bifurcation", 12, "ready");                        // idempotent
  EXPECT_EQ(States(Parse(*metrics), "bifurcation", "12"), OneStateAt1("ready"));
  metrics->SetModelVersionState("bifurcation", 13, "failed");
  EXPECT_EQ(States(Parse(*metrics), "bifurcation", "13"), OneStateAt1("failed"));

  // Not a state, not a model name, not a version: nothing changes, nothing is added.
  const std::string before = metrics->RenderPrometheusText();
  metrics->SetModelVersionState("bifurcation", 12, "READY");
  metrics->SetModelVersionState("bifurcation", 12, "");
  metrics->SetModelVersionState("bad model", 1, "ready");
  metrics->SetModelVersionState("", 1, "ready");
  metrics->SetModelVersionState("bifurcation", 0, "ready");
  metrics->SetModelVersionState("bifurcation", -1, "ready");
  EXPECT_EQ(metrics->RenderPrometheusText(), before);

  // The exact text of a series.
  EXPECT_NE(before.find("seam_model_version_state{model=\"bifurcation\",version=\"12\",state=\"ready\"} 1\n"),
            std::string::npos)
      << before;

  metrics->SetModelVersionState("bifurcation", 12, "unloading");
  EXPECT_EQ(States(Parse(*metrics), "bifurcation", "12"), OneStateAt1("unloading"));
}

TEST(ServerMetricsTest, RemoveModelVersionDropsItsStateSeriesOnly) {
  auto metrics = Make();
  RequestTimings timings;
  timings.total_us = 1000;
  metrics->SetModelVersionState("bifurcation", 12, "ready");
  metrics->SetModelVersionState("bifurcation", 13, "ready");
  metrics->RecordRequest(StatusCode::kOk, "seam", timings, "bifurcation", 12);
  metrics->SetModelVersionState("bifurcation", 12, "unloading");
  metrics->RemoveModelVersion("bifurcation", 12);
  ParsedExposition p = Parse(*metrics);
  EXPECT_TRUE(States(p, "bifurcation", "12").empty());
  EXPECT_EQ(States(p, "bifurcation", "13"), OneStateAt1("ready"));
  // The request series stay, so the counter does not go backwards.
  EXPECT_EQ(p.Value("seam_requests_total", Req("OK", "seam", "bifurcation", "12")), 1.0);
  EXPECT_EQ(p.Value("seam_request_seconds_count", Lat("seam", "", "bifurcation", "12")), 1.0);

  metrics->RemoveModelVersion("bifurcation", 12);  // again: nothing left to remove
  metrics->RemoveModelVersion("never-loaded", 1);
  EXPECT_EQ(States(Parse(*metrics), "bifurcation", "13"), OneStateAt1("ready"));

  // Loaded again later: fresh series.
  metrics->SetModelVersionState("bifurcation", 12, "loading");
  EXPECT_EQ(States(Parse(*metrics), "bifurcation", "12"), OneStateAt1("loading"));
  metrics->RemoveModelVersion("bifurcation", 12);
  metrics->RemoveModelVersion("bifurcation", 13);
  p = Parse(*metrics);
  EXPECT_EQ(std::count_if(p.samples.begin(), p.samples.end(),
                          [](const auto& s) { return s.name == "seam_model_version_state"; }),
            0);
  EXPECT_EQ(p.types.at("seam_model_version_state"), "gauge");  // the family stays declared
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
  EXPECT_EQ(Parse(*metrics).Value("seam_build_info", {{"version", SEAM_SERVER_VERSION}, {"model", "m"}}), 1.0);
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
  threads.reserve(kThreads);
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
    EXPECT_EQ(p.Value("seam_requests_total", Req("OK", method)), 2.0 * kRequests * 9 / 10);
    EXPECT_EQ(p.Value("seam_requests_total", Req("DEADLINE_EXCEEDED", method)), 2.0 * kRequests / 10);
    EXPECT_EQ(p.Value("seam_request_seconds_count", Lat(method)), 2.0 * kRequests);
  }
  EXPECT_EQ(p.Value("seam_inflight_requests"), 0.0);
}

TEST(ServerMetricsTest, ConcurrentRequestsAcrossModelsAndVersionsGiveExactCounts) {
  ServerMetricsOptions options;
  options.max_versions_per_model = 2;  // version 3 races into "other"
  auto metrics = Make(options);
  constexpr int kThreads = 4;
  constexpr int kRequests = 3000;
  std::vector<std::thread> threads;
  threads.reserve(kThreads);
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      RequestTimings timings;
      timings.total_us = 1000;
      const std::string model = t % 2 == 0 ? "bifurcation" : "pi05-libero";
      for (int i = 0; i < kRequests; ++i) {
        metrics->RecordRequest(StatusCode::kOk, "seam", timings, model, 1 + i % 3);
        if (i % 100 == 0) metrics->SetModelVersionState(model, 1 + i % 3, i % 200 == 0 ? "ready" : "loading");
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  const ParsedExposition p = Parse(*metrics);
  for (const char* model : {"bifurcation", "pi05-libero"}) {
    // Which two versions took the slots depends on the race; the total does not.
    double total = 0;
    int versions = 0;
    for (const char* version : {"1", "2", "3", "other"}) {
      const std::optional<double> count = p.Value("seam_requests_total", Req("OK", "seam", model, version));
      total += count.value_or(0);
      versions += count.has_value();
      EXPECT_EQ(p.Value("seam_request_seconds_count", Lat("seam", "", model, version)), count);
    }
    EXPECT_EQ(total, 2.0 * kRequests) << model;
    EXPECT_EQ(versions, 3) << model;
    EXPECT_TRUE(p.Value("seam_requests_total", Req("OK", "seam", model, "other")).has_value()) << model;
  }
}

}  // namespace
}  // namespace seam
