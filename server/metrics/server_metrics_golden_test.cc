// The golden list of what /metrics exposes: every family's name, type, help text, label
// keys, sample names and (histograms) bucket bounds as `le` spells them. It was recorded
// from the server's exposition before the metrics moved onto prometheus-cpp, and the move
// kept it identical; a change to any metric's identity must change this list on purpose
// (the openpi endpoint added seam_protocol_requests_total and seam_openpi_connections; the
// model repository added the model and version labels to the request families, and
// seam_model_version_state).
#include <gtest/gtest.h>

#include <map>
#include <set>
#include <string>
#include <vector>

#include "server/metrics/exposition_format_test_util.h"
#include "server/metrics/server_metrics.h"

namespace seam {
namespace {

using metrics_test::ParsedExposition;

// Every family of the server's metric set, one line each, sorted by name:
//   <name> <type> labels={<keys>} samples={<suffixes>} [le={<bounds>}] help="<help>"
const char* const kGolden =
    "seam_active_sessions gauge labels={} samples={} help=\"Open robot sessions.\"\n"
    "seam_batch_size histogram labels={} samples={_bucket,_count,_sum} "
    "le={1,2,4,8,16,32,64,128,256,+Inf} help=\"Requests computed together in one batch.\"\n"
    "seam_build_info gauge labels={model,version} samples={} "
    "help=\"Always 1; the labels name the server version and the loaded model.\"\n"
    "seam_denoise_seconds histogram labels={method,model,version} samples={_bucket,_count,_sum} "
    "le={0.0001,0.0002,0.0005,0.001,0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.5,1,2,5,10,20,30,+Inf} "
    "help=\"Time of the action expert's denoising loop.\"\n"
    "seam_inflight_requests gauge labels={} samples={} help=\"Requests received and not yet answered.\"\n"
    "seam_join_boundary_jerk histogram labels={method} samples={_bucket,_count,_sum} "
    "le={1e-05,2e-05,5e-05,0.0001,0.0002,0.0005,0.001,0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.5,1,2,5,10,+Inf} "
    "help=\"Boundary jerk |a[t+1] - 2a[t] + a[t-1]| per chunk join, robot units.\"\n"
    "seam_join_boundary_jerk_mean gauge labels={method} samples={} "
    "help=\"Mean boundary jerk |a[t+1] - 2a[t] + a[t-1]| over all joins since start (the paper's BJ), "
    "robot units.\"\n"
    "seam_join_discontinuity histogram labels={method} samples={_bucket,_count,_sum} "
    "le={1e-05,2e-05,5e-05,0.0001,0.0002,0.0005,0.001,0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.5,1,2,5,10,+Inf} "
    "help=\"Chunk discontinuity |a[t] - a[t-1]| per chunk join, robot units.\"\n"
    "seam_join_discontinuity_mean gauge labels={method} samples={} "
    "help=\"Mean chunk discontinuity |a[t] - a[t-1]| over all joins since start (the paper's CD), robot "
    "units.\"\n"
    "seam_joins_total counter labels={method} samples={} help=\"Chunk joins recorded for smoothness telemetry.\"\n"
    "seam_model_version_state gauge labels={model,state,version} samples={} "
    "help=\"1 for the current state of a model version (loading, ready, failed, unloading), 0 for its other "
    "states.\"\n"
    "seam_openpi_connections gauge labels={} samples={} help=\"Open openpi WebSocket connections.\"\n"
    "seam_prefix_seconds histogram labels={method,model,version} samples={_bucket,_count,_sum} "
    "le={0.0001,0.0002,0.0005,0.001,0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.5,1,2,5,10,20,30,+Inf} "
    "help=\"Time of the vision-language prefix pass.\"\n"
    "seam_preprocess_seconds histogram labels={method,model,version} samples={_bucket,_count,_sum} "
    "le={0.0001,0.0002,0.0005,0.001,0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.5,1,2,5,10,20,30,+Inf} "
    "help=\"Time spent preprocessing the observation.\"\n"
    "seam_protocol_requests_total counter labels={code,protocol} samples={} "
    "help=\"Finished Infer requests by the protocol that carried them (grpc, openpi) and status code, refusals "
    "before validation included.\"\n"
    "seam_queue_depth gauge labels={} samples={} help=\"Requests waiting in the worker queue.\"\n"
    "seam_queue_seconds histogram labels={method,model,version} samples={_bucket,_count,_sum} "
    "le={0.0001,0.0002,0.0005,0.001,0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.5,1,2,5,10,20,30,+Inf} "
    "help=\"Time a request waited in the worker queue.\"\n"
    "seam_request_seconds histogram labels={method,model,version} samples={_bucket,_count,_sum} "
    "le={0.0001,0.0002,0.0005,0.001,0.002,0.005,0.01,0.02,0.05,0.1,0.2,0.5,1,2,5,10,20,30,+Inf} "
    "help=\"Whole request time on the server.\"\n"
    "seam_requests_total counter labels={code,method,model,version} samples={} "
    "help=\"Finished requests by gRPC status code, requested method, and the model and version that "
    "answered.\"\n";

std::string Join(const std::set<std::string>& items) {
  std::string out;
  for (const std::string& item : items) out += (out.empty() ? "" : ",") + item;
  return out;
}

// The golden description of a parsed exposition; with `with_samples` false, only what a
// family declares (name, type, help), for an exposition where most families are empty.
std::string Describe(const ParsedExposition& p, bool with_samples) {
  std::string out;
  for (const auto& [family, type] : p.types) {
    std::set<std::string> keys, suffixes;
    std::vector<std::string> bounds;  // in exposition order, the first label set's
    std::map<std::string, std::string> first_series;
    for (const metrics_test::ParsedSample& s : p.samples) {
      if (s.name.compare(0, family.size(), family) != 0) continue;
      const std::string suffix = s.name.substr(family.size());
      if (!suffix.empty() && (type != "histogram" || (suffix != "_bucket" && suffix != "_sum" && suffix != "_count")))
        continue;  // another family whose name starts with this one's
      if (!suffix.empty()) suffixes.insert(suffix);
      std::map<std::string, std::string> series;
      for (const auto& [key, value] : s.labels) {
        if (suffix == "_bucket" && key == "le") continue;
        keys.insert(key);
        series.emplace(key, value);
      }
      if (suffix == "_bucket") {
        if (bounds.empty()) first_series = series;
        if (series == first_series) bounds.push_back(s.labels.at("le"));
      }
    }
    out += family + " " + type;
    if (with_samples) {
      out += " labels={" + Join(keys) + "} samples={" + Join(suffixes) + "}";
      if (type == "histogram") {
        std::string le;
        for (const std::string& bound : bounds) le += (le.empty() ? "" : ",") + bound;
        out += " le={" + le + "}";
      }
    }
    const auto help = p.helps.find(family);
    out += " help=\"" + (help != p.helps.end() ? help->second : std::string("<none>")) + "\"\n";
  }
  return out;
}

// kGolden without what only samples show.
std::string DeclaredPartOfGolden() {
  std::string out;
  const std::string golden = kGolden;
  size_t start = 0;
  while (start < golden.size()) {
    const size_t end = golden.find('\n', start);
    const std::string line = golden.substr(start, end - start);
    start = end + 1;
    const size_t name_end = line.find(' ');
    const size_t type_end = line.find(' ', name_end + 1);
    out += line.substr(0, type_end) + line.substr(line.find(" help=\"")) + "\n";
  }
  return out;
}

ParsedExposition Parse(const std::string& text) {
  std::string error;
  auto parsed = metrics_test::ParseExposition(text, &error);
  EXPECT_TRUE(parsed.has_value()) << error << "\n" << text;
  return parsed.value_or(ParsedExposition{});
}

TEST(ServerMetricsGoldenTest, EveryFamilyKeepsItsNameTypeHelpLabelsAndBuckets) {
  auto created = ServerMetrics::Create();
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  ServerMetrics& metrics = *created.value();
  // One of everything, so every family has a series to show its labels.
  RequestTimings timings;
  timings.queue_us = 100;
  timings.preprocess_us = 200;
  timings.prefix_us = 300;
  timings.denoise_us = 400;
  timings.total_us = 1000;
  metrics.RecordRequest(StatusCode::kOk, "seam", timings, "bifurcation", 12);
  metrics.SetModelVersionState("bifurcation", 12, "ready");
  metrics.RecordProtocolRequest("openpi", StatusCode::kOk);
  metrics.RecordBatch(2);
  metrics.SetActiveSessions(1);
  metrics.SetOpenpiConnections(1);
  metrics.SetQueueDepth(1);
  ServerMetrics::InflightRequest inflight = metrics.TrackInflight();
  const float previous[] = {0.0f};
  const float head[] = {1.0f, 1.0f};
  ASSERT_TRUE(metrics.RecordJoin("seam", previous, head, 1).ok());

  const std::string text = metrics.RenderPrometheusText();
  EXPECT_EQ(Describe(Parse(text), /*with_samples=*/true), kGolden) << text;
}

TEST(ServerMetricsGoldenTest, AFreshServerDeclaresEveryFamily) {
  auto created = ServerMetrics::Create();
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  const std::string text = created.value()->RenderPrometheusText();
  EXPECT_EQ(Describe(Parse(text), /*with_samples=*/false), DeclaredPartOfGolden()) << text;
}

}  // namespace
}  // namespace seam
