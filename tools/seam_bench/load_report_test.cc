// The load tester's statistics and outputs on hand-made samples: percentiles against
// NumPy's "linear" values, throughput, the status histogram, per-method counts, the
// server breakdown, and the shape of the table, JSON and CSV.
#include "tools/seam_bench/load_report.h"

#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace seam::load {
namespace {

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::stringstream in(text);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

std::vector<std::string> Fields(const std::string& line) {
  std::vector<std::string> fields;
  std::stringstream in(line);
  std::string field;
  while (std::getline(in, field, ',')) fields.push_back(field);
  if (!line.empty() && line.back() == ',') fields.emplace_back();
  return fields;
}

RequestSample Ok(const std::string& method, double latency_ms, int64_t total_us = 1000) {
  RequestSample s;
  s.method = method;
  s.latency_ms = latency_ms;
  s.server = ServerTimingUs{100, 200, 300, 400, 50, total_us};
  return s;
}

RequestSample Error(const std::string& method, StatusCode code, double latency_ms) {
  RequestSample s;
  s.method = method;
  s.code = code;
  s.latency_ms = latency_ms;
  return s;
}

// 8 OK requests (seam 10..40 ms, baseline 50..80 ms), 2 RESOURCE_EXHAUSTED, 1 DEADLINE_EXCEEDED.
std::vector<RequestSample> MixedSamples() {
  std::vector<RequestSample> samples;
  for (int i = 1; i <= 4; ++i) samples.push_back(Ok("seam", 10.0 * i, 2000));
  for (int i = 5; i <= 8; ++i) samples.push_back(Ok("baseline", 10.0 * i, 4000));
  samples[0].guidance_skipped = true;  // the first SEAM request had no tail
  samples.push_back(Error("seam", StatusCode::kResourceExhausted, 0.5));
  samples.push_back(Error("baseline", StatusCode::kResourceExhausted, 0.7));
  samples.push_back(Error("seam", StatusCode::kDeadlineExceeded, 1000.0));
  return samples;
}

TEST(LoadPercentileTest, MatchesNumpyLinearInterpolation) {
  const std::vector<double> x = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  // numpy.percentile(range(1, 11), [0, 50, 90, 95, 99, 100]) = 1, 5.5, 9.1, 9.55, 9.91, 10
  EXPECT_DOUBLE_EQ(Percentile(x, 0), 1.0);
  EXPECT_DOUBLE_EQ(Percentile(x, 50), 5.5);
  EXPECT_NEAR(Percentile(x, 90), 9.1, 1e-12);
  EXPECT_NEAR(Percentile(x, 95), 9.55, 1e-12);
  EXPECT_NEAR(Percentile(x, 99), 9.91, 1e-12);
  EXPECT_DOUBLE_EQ(Percentile(x, 100), 10.0);
  // numpy.percentile([10, 20, 40, 80], 25) = 17.5, 75 → 50
  EXPECT_DOUBLE_EQ(Percentile({10, 20, 40, 80}, 25), 17.5);
  EXPECT_DOUBLE_EQ(Percentile({10, 20, 40, 80}, 75), 50.0);
}

TEST(LoadPercentileTest, EdgeCases) {
  EXPECT_EQ(Percentile({}, 50), 0.0);
  EXPECT_EQ(Percentile({7.0}, 0), 7.0);
  EXPECT_EQ(Percentile({7.0}, 99), 7.0);
  EXPECT_EQ(Percentile({1.0, 3.0}, 150), 3.0);  // clamped to [0, 100]
  EXPECT_EQ(Percentile({1.0, 3.0}, -5), 1.0);
}

TEST(LoadLatencySummaryTest, SortsAndSummarizes) {
  const LatencySummary s = SummarizeLatencies({5, 1, 4, 2, 3});
  EXPECT_EQ(s.count, 5);
  EXPECT_DOUBLE_EQ(s.mean_ms, 3.0);
  EXPECT_DOUBLE_EQ(s.min_ms, 1.0);
  EXPECT_DOUBLE_EQ(s.max_ms, 5.0);
  EXPECT_DOUBLE_EQ(s.p50_ms, 3.0);
  EXPECT_NEAR(s.p90_ms, 4.6, 1e-12);
  EXPECT_NEAR(s.p99_ms, 4.96, 1e-12);
  EXPECT_LE(s.p50_ms, s.p90_ms);
  EXPECT_LE(s.p90_ms, s.p95_ms);
  EXPECT_LE(s.p95_ms, s.p99_ms);
  EXPECT_LE(s.p99_ms, s.max_ms);
  const LatencySummary empty = SummarizeLatencies({});
  EXPECT_EQ(empty.count, 0);
  EXPECT_EQ(empty.p99_ms, 0.0);
}

TEST(LoadLevelStatsTest, CountsThroughputAndStatusHistogram) {
  const LevelStats l = SummarizeLevel(4, MixedSamples(), 2.0, {"seam", "baseline"});
  EXPECT_EQ(l.concurrency, 4);
  EXPECT_EQ(l.requests, 11);
  EXPECT_EQ(l.ok, 8);
  EXPECT_EQ(l.errors, 3);
  EXPECT_DOUBLE_EQ(l.throughput_rps, 4.0);  // 8 OK / 2 s
  EXPECT_DOUBLE_EQ(l.request_rps, 5.5);
  // Sorted by code number: OK (0), DEADLINE_EXCEEDED (4), RESOURCE_EXHAUSTED (8).
  ASSERT_EQ(l.status_codes.size(), 3u);
  EXPECT_EQ(l.status_codes[0], (std::pair<std::string, int64_t>{"OK", 8}));
  EXPECT_EQ(l.status_codes[1], (std::pair<std::string, int64_t>{"DEADLINE_EXCEEDED", 1}));
  EXPECT_EQ(l.status_codes[2], (std::pair<std::string, int64_t>{"RESOURCE_EXHAUSTED", 2}));
  int64_t histogram_total = 0;
  for (const auto& [name, count] : l.status_codes) histogram_total += count;
  EXPECT_EQ(histogram_total, l.requests);
}

TEST(LoadLevelStatsTest, LatencyIsOverOkRequestsOnly) {
  const LevelStats l = SummarizeLevel(4, MixedSamples(), 2.0, {"seam", "baseline"});
  EXPECT_EQ(l.latency.count, 8);
  EXPECT_DOUBLE_EQ(l.latency.min_ms, 10.0);  // not the 0.5 ms RESOURCE_EXHAUSTED
  EXPECT_DOUBLE_EQ(l.latency.max_ms, 80.0);  // not the 1000 ms DEADLINE_EXCEEDED
  EXPECT_DOUBLE_EQ(l.latency.mean_ms, 45.0);
  EXPECT_DOUBLE_EQ(l.latency.p50_ms, 45.0);
  EXPECT_NEAR(l.latency.p90_ms, 73.0, 1e-9);
  EXPECT_NEAR(l.latency.p99_ms, 79.3, 1e-9);
}

TEST(LoadLevelStatsTest, PerMethodCountsInMixOrder) {
  const LevelStats l = SummarizeLevel(4, MixedSamples(), 2.0, {"seam", "baseline", "bid"});
  ASSERT_EQ(l.methods.size(), 3u);
  EXPECT_EQ(l.methods[0].first, "seam");
  EXPECT_EQ(l.methods[0].second.requests, 6);
  EXPECT_EQ(l.methods[0].second.ok, 4);
  EXPECT_EQ(l.methods[0].second.guidance_skipped, 1);
  EXPECT_DOUBLE_EQ(l.methods[0].second.latency.p50_ms, 25.0);
  EXPECT_EQ(l.methods[1].first, "baseline");
  EXPECT_EQ(l.methods[1].second.requests, 5);
  EXPECT_EQ(l.methods[1].second.ok, 4);
  EXPECT_DOUBLE_EQ(l.methods[1].second.latency.max_ms, 80.0);
  EXPECT_EQ(l.methods[2].first, "bid");  // in the mix, never drawn
  EXPECT_EQ(l.methods[2].second.requests, 0);
  // A method missing from the order still gets a row, after the listed ones.
  const LevelStats unordered = SummarizeLevel(1, MixedSamples(), 1.0);
  ASSERT_EQ(unordered.methods.size(), 2u);
  EXPECT_EQ(unordered.methods[0].first, "seam");
}

TEST(LoadLevelStatsTest, ServerBreakdownIsTheMeanOverOkReplies) {
  const LevelStats l = SummarizeLevel(4, MixedSamples(), 2.0, {"seam", "baseline"});
  EXPECT_DOUBLE_EQ(l.server.queue_ms, 0.1);
  EXPECT_DOUBLE_EQ(l.server.preprocess_ms, 0.2);
  EXPECT_DOUBLE_EQ(l.server.prefix_ms, 0.3);
  EXPECT_DOUBLE_EQ(l.server.denoise_ms, 0.4);
  EXPECT_DOUBLE_EQ(l.server.guidance_ms, 0.05);
  EXPECT_DOUBLE_EQ(l.server.total_ms, 3.0);  // (4 · 2 ms + 4 · 4 ms) / 8
  EXPECT_DOUBLE_EQ(l.client_overhead_ms, 42.0);
}

TEST(LoadLevelStatsTest, OverheadPercentilesArePerRequest) {
  // The slow requests are slow on the server: per request, the transport costs 1, 2 or 3 ms,
  // which the difference of the latency and server percentiles would not show.
  const std::vector<RequestSample> samples = {Ok("seam", 11.0, 10000), Ok("seam", 102.0, 100000),
                                              Ok("seam", 53.0, 50000), Error("seam", StatusCode::kUnavailable, 0.5)};
  const LevelStats l = SummarizeLevel(1, samples, 1.0);
  EXPECT_EQ(l.client_overhead.count, 3);
  EXPECT_DOUBLE_EQ(l.client_overhead.min_ms, 1.0);
  EXPECT_DOUBLE_EQ(l.client_overhead.p50_ms, 2.0);  // 102 − 100, between 1 and 3
  EXPECT_DOUBLE_EQ(l.client_overhead.p90_ms, 2.8);  // h = 1.8
  EXPECT_DOUBLE_EQ(l.client_overhead.max_ms, 3.0);
  const nlohmann::ordered_json j = LevelJson(l);
  EXPECT_DOUBLE_EQ(j["client_overhead_percentiles_ms"]["p50"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(j["client_overhead_percentiles_ms"]["p90"].get<double>(), 2.8);
}

TEST(LoadLevelStatsTest, MeanBatchSizeIsOverOkReplies) {
  std::vector<RequestSample> samples = {Ok("seam", 10), Ok("seam", 10), Error("seam", StatusCode::kUnavailable, 1)};
  samples[0].server.batch_size = 1;
  samples[1].server.batch_size = 3;
  samples[2].server.batch_size = 100;  // an error reply carries no timing; it must not count
  const LevelStats l = SummarizeLevel(2, samples, 1.0);
  EXPECT_DOUBLE_EQ(l.server.batch_size, 2.0);
  EXPECT_DOUBLE_EQ(LevelJson(l)["mean_batch_size"].get<double>(), 2.0);
}

TEST(LoadLevelStatsTest, EmptyAndZeroWall) {
  const LevelStats l = SummarizeLevel(2, {}, 0.0, {"seam"});
  EXPECT_EQ(l.requests, 0);
  EXPECT_EQ(l.throughput_rps, 0.0);
  EXPECT_TRUE(l.status_codes.empty());
  EXPECT_EQ(l.server.total_ms, 0.0);
  ASSERT_EQ(l.methods.size(), 1u);
  const LevelStats no_wall = SummarizeLevel(2, MixedSamples(), 0.0);
  EXPECT_EQ(no_wall.throughput_rps, 0.0);
}

std::vector<LevelStats> TwoLevels() {
  LevelStats one = SummarizeLevel(1, MixedSamples(), 2.0, {"seam", "baseline"});
  one.warmup_requests = 2;
  std::vector<RequestSample> ok_only;
  for (int i = 0; i < 20; ++i) ok_only.push_back(Ok("seam", 20.0 + i));
  LevelStats two = SummarizeLevel(8, ok_only, 1.0, {"seam", "baseline"});
  two.warmup_requests = 16;
  return {one, two};
}

TEST(LoadReportJsonTest, HoldsLevelsSettingsAndMachine) {
  const nlohmann::ordered_json settings = {{"mode", "tail"}, {"concurrency", {1, 8}}};
  const nlohmann::ordered_json model = {{"name", "tiny"}};
  MachineInfo machine;
  machine.cpu_model = "test CPU";
  machine.hardware_threads = 2;
  const nlohmann::ordered_json j = LoadReportJson(TwoLevels(), settings, model, machine, "2025-01-01T00:00:00Z");
  EXPECT_EQ(j["benchmark"], "load");
  EXPECT_EQ(j["schema_version"], 1);
  EXPECT_EQ(j["date"], "2025-01-01T00:00:00Z");
  EXPECT_EQ(j["settings"], settings);
  EXPECT_EQ(j["model"]["name"], "tiny");
  EXPECT_EQ(j["machine"]["cpu"], "test CPU");
  EXPECT_EQ(j["machine"]["hardware_threads"], 2);
  ASSERT_EQ(j["levels"].size(), 2u);
  const auto& l = j["levels"][0];
  for (const char* key :
       {"concurrency",     "wall_s",       "requests",     "ok",      "errors",         "throughput_rps",
        "request_rps",     "mean_ms",      "min_ms",       "p50_ms",  "p90_ms",         "p95_ms",
        "p99_ms",          "max_ms",       "status_codes", "methods", "server_mean_ms", "client_overhead_ms",
        "warmup_requests", "warmup_errors"}) {
    EXPECT_TRUE(l.contains(key)) << key;
  }
  for (const char* key : {"p50", "p90", "p99"}) EXPECT_TRUE(l["client_overhead_percentiles_ms"].contains(key)) << key;
  EXPECT_EQ(l["concurrency"], 1);
  EXPECT_EQ(l["errors"], 3);
  EXPECT_DOUBLE_EQ(l["throughput_rps"].get<double>(), 4.0);
  EXPECT_EQ(l["status_codes"]["OK"], 8);
  EXPECT_EQ(l["status_codes"]["RESOURCE_EXHAUSTED"], 2);
  EXPECT_EQ(l["methods"]["seam"]["requests"], 6);
  EXPECT_EQ(l["methods"]["seam"]["guidance_skipped"], 1);
  for (const char* key : {"queue", "preprocess", "prefix", "denoise", "guidance", "total"}) {
    EXPECT_TRUE(l["server_mean_ms"].contains(key)) << key;
  }
  EXPECT_EQ(j["levels"][1]["concurrency"], 8);
  EXPECT_EQ(j["levels"][1]["warmup_requests"], 16);
  EXPECT_EQ(j["levels"][1]["status_codes"].size(), 1u);
  // Survives a round trip through text.
  EXPECT_EQ(nlohmann::ordered_json::parse(j.dump(2)), j);
}

TEST(LoadCsvTest, HeaderAndOneRowPerLevel) {
  const std::vector<std::string> lines = Lines(LevelsCsv(TwoLevels()));
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_EQ(lines[0], kCsvColumns);
  const std::vector<std::string> header = Fields(lines[0]);
  for (size_t i = 1; i < lines.size(); ++i) {
    const std::vector<std::string> row = Fields(lines[i]);
    ASSERT_EQ(row.size(), header.size()) << lines[i];
    const auto column = [&](const std::string& name) {
      for (size_t c = 0; c < header.size(); ++c) {
        if (header[c] == name) return row[c];
      }
      return std::string("<missing>");
    };
    if (i == 1) {
      EXPECT_EQ(column("concurrency"), "1");
      EXPECT_EQ(column("errors"), "3");
      EXPECT_EQ(column("throughput_rps"), "4.0000");
      EXPECT_EQ(column("status_codes"), "OK=8;DEADLINE_EXCEEDED=1;RESOURCE_EXHAUSTED=2");
      EXPECT_EQ(column("methods"), "seam=6;baseline=5");
    } else {
      EXPECT_EQ(column("concurrency"), "8");
      EXPECT_EQ(column("status_codes"), "OK=20");
      EXPECT_EQ(column("warmup_requests"), "16");
    }
  }
}

TEST(LoadTableTest, OneRowPerLevel) {
  const std::vector<std::string> lines = Lines(LevelsTable(TwoLevels()));
  ASSERT_EQ(lines.size(), 4u);  // header, separator, two levels
  EXPECT_EQ(lines[0].rfind("| concurrency |", 0), 0u);
  EXPECT_EQ(lines[2].rfind("| 1 | 11 | 8 | 3 | 4.00 |", 0), 0u) << lines[2];
  EXPECT_NE(lines[2].find("RESOURCE_EXHAUSTED 2"), std::string::npos);
  EXPECT_EQ(lines[3].rfind("| 8 | 20 | 20 | 0 | 20.00 |", 0), 0u) << lines[3];
}

RequestSample Versioned(RequestSample s, int64_t requested, int64_t answered) {
  s.requested_version = requested;
  s.model_version = answered;
  return s;
}

// A 90/10 mix: v12 answers 6 OK (10..60 ms) and fails once; v13 answers 2 OK (100, 200 ms)
// and fails twice with UNAVAILABLE (still loading); one request named v13 and was answered
// by v12 (a mismatch), and one named nothing and failed.
std::vector<RequestSample> VersionedSamples() {
  std::vector<RequestSample> samples;
  for (int i = 1; i <= 6; ++i) samples.push_back(Versioned(Ok("seam", 10.0 * i), 12, 12));
  samples.push_back(Versioned(Error("seam", StatusCode::kResourceExhausted, 0.5), 12, 0));
  samples.push_back(Versioned(Ok("seam", 100.0), 13, 13));
  samples.push_back(Versioned(Ok("baseline", 200.0), 13, 13));
  samples.push_back(Versioned(Error("seam", StatusCode::kUnavailable, 1.0), 13, 0));
  samples.push_back(Versioned(Error("baseline", StatusCode::kUnavailable, 2.0), 13, 0));
  samples.push_back(Versioned(Ok("seam", 70.0), 13, 12));
  samples.push_back(Versioned(Error("seam", StatusCode::kDeadlineExceeded, 3.0), 0, 0));
  return samples;
}

TEST(LoadVersionStatsTest, OkByTheVersionThatAnsweredErrorsByTheVersionNamed) {
  const LevelStats l = SummarizeLevel(4, VersionedSamples(), 2.0, {"seam", "baseline"});
  EXPECT_EQ(l.requests, 13);
  ASSERT_EQ(l.versions.size(), 3u);
  EXPECT_EQ(l.versions[0].first, 0);
  EXPECT_EQ(l.versions[1].first, 12);
  EXPECT_EQ(l.versions[2].first, 13);

  const VersionStats& none = l.versions[0].second;
  EXPECT_EQ(none.requests, 1);
  EXPECT_EQ(none.errors, 1);
  EXPECT_EQ(none.requested, 1);
  EXPECT_EQ(none.latency.count, 0);

  const VersionStats& v12 = l.versions[1].second;
  EXPECT_EQ(v12.requests, 8);  // 6 OK + 1 failed that named it + 1 OK that named v13
  EXPECT_EQ(v12.ok, 7);
  EXPECT_EQ(v12.errors, 1);
  EXPECT_EQ(v12.requested, 7);
  std::map<std::string, int64_t> codes(v12.status_codes.begin(), v12.status_codes.end());
  EXPECT_EQ(codes, (std::map<std::string, int64_t>{{"OK", 7}, {"RESOURCE_EXHAUSTED", 1}}));
  EXPECT_EQ(v12.latency.count, 7);
  EXPECT_DOUBLE_EQ(v12.latency.p50_ms, 40.0);  // 10, 20, ..., 70
  EXPECT_DOUBLE_EQ(v12.latency.max_ms, 70.0);

  const VersionStats& v13 = l.versions[2].second;
  EXPECT_EQ(v13.requests, 4);
  EXPECT_EQ(v13.ok, 2);
  EXPECT_EQ(v13.errors, 2);
  EXPECT_EQ(v13.requested, 5);
  EXPECT_EQ(v13.status_codes, (std::vector<std::pair<std::string, int64_t>>{{"OK", 2}, {"UNAVAILABLE", 2}}));
  EXPECT_DOUBLE_EQ(v13.latency.mean_ms, 150.0);
  EXPECT_DOUBLE_EQ(v13.latency.p90_ms, 190.0);  // linear between 100 and 200

  EXPECT_EQ(l.version_mismatches, 1);
  // The per-version figures add up to the level's.
  int64_t requests = 0, ok = 0;
  for (const auto& [version, v] : l.versions) {
    requests += v.requests;
    ok += v.ok;
  }
  EXPECT_EQ(requests, l.requests);
  EXPECT_EQ(ok, l.ok);
}

TEST(LoadVersionStatsTest, JsonBreaksEachLevelDownAndKeepsTheOldFields) {
  const LevelStats l = SummarizeLevel(4, VersionedSamples(), 2.0, {"seam", "baseline"});
  const nlohmann::ordered_json j = LevelJson(l);
  ASSERT_TRUE(j.contains("versions"));
  EXPECT_EQ(j["versions"].size(), 3u);
  EXPECT_EQ(j["versions"].begin().key(), "0");  // ascending
  const auto& v13 = j["versions"]["13"];
  EXPECT_EQ(v13["requests"], 4);
  EXPECT_EQ(v13["ok"], 2);
  EXPECT_EQ(v13["errors"], 2);
  EXPECT_EQ(v13["requested"], 5);
  EXPECT_EQ(v13["status_codes"]["UNAVAILABLE"], 2);
  for (const char* key : {"mean_ms", "min_ms", "p50_ms", "p90_ms", "p95_ms", "p99_ms", "max_ms"}) {
    EXPECT_TRUE(v13.contains(key)) << key;
  }
  EXPECT_DOUBLE_EQ(j["versions"]["12"]["p50_ms"].get<double>(), 40.0);
  EXPECT_EQ(j["version_mismatches"], 1);
  EXPECT_EQ(j["requests"], 13);
  EXPECT_EQ(j["status_codes"]["UNAVAILABLE"], 2);
  // The keys before "versions" are exactly the earlier schema's, in its order.
  std::vector<std::string> keys;
  for (const auto& item : j.items()) keys.push_back(item.key());
  const std::vector<std::string> expected = {"concurrency",
                                             "wall_s",
                                             "requests",
                                             "ok",
                                             "errors",
                                             "throughput_rps",
                                             "request_rps",
                                             "mean_ms",
                                             "min_ms",
                                             "p50_ms",
                                             "p90_ms",
                                             "p95_ms",
                                             "p99_ms",
                                             "max_ms",
                                             "status_codes",
                                             "methods",
                                             "server_mean_ms",
                                             "mean_batch_size",
                                             "client_overhead_ms",
                                             "client_overhead_percentiles_ms",
                                             "warmup_requests",
                                             "warmup_errors",
                                             "versions",
                                             "version_mismatches",
                                             "first_errors"};
  EXPECT_EQ(keys, expected);
}

TEST(LoadVersionStatsTest, TableShowsVersionsOnlyWhenThereAreSeveral) {
  // One version (and failures that named none) is not a comparison: no second table.
  std::vector<RequestSample> one;
  for (int i = 1; i <= 3; ++i) one.push_back(Versioned(Ok("seam", 10.0 * i), 0, 1));
  one.push_back(Error("seam", StatusCode::kResourceExhausted, 0.5));
  const std::vector<LevelStats> single = {SummarizeLevel(1, one, 1.0)};
  EXPECT_EQ(VersionsTable(single), "");
  EXPECT_EQ(Lines(LevelsTable(single)).size(), 3u);
  EXPECT_EQ(VersionsTable(TwoLevels()), "");  // samples from a server that names no version

  const std::vector<LevelStats> mixed = {SummarizeLevel(4, VersionedSamples(), 2.0)};
  const std::vector<std::string> table = Lines(VersionsTable(mixed));
  ASSERT_EQ(table.size(), 5u);  // header, separator, versions 0, 12, 13
  EXPECT_EQ(table[0].rfind("| concurrency | version | requests | share % |", 0), 0u) << table[0];
  EXPECT_EQ(table[2].rfind("| 4 | unnamed | 1 | 7.7 | 0 | 1 |", 0), 0u) << table[2];
  EXPECT_EQ(table[3].rfind("| 4 | 12 | 8 | 61.5 | 7 | 1 | 40.00 | 40.00 |", 0), 0u) << table[3];
  EXPECT_NE(table[3].find("OK 7, RESOURCE_EXHAUSTED 1"), std::string::npos) << table[3];
  EXPECT_EQ(table[4].rfind("| 4 | 13 | 4 | 30.8 | 2 | 2 | 150.00 |", 0), 0u) << table[4];

  // LevelsTable: the level rows, a blank line, then the same per-version table.
  const std::vector<std::string> both = Lines(LevelsTable(mixed));
  ASSERT_EQ(both.size(), 3u + 1u + 5u);
  EXPECT_EQ(both[3], "");
  EXPECT_EQ(both[4], table[0]);
  EXPECT_EQ(both[8], table[4]);
}

TEST(LoadFirstErrorsTest, SaysWhyPerLevelAndCodeAndInTheJson) {
  LevelStats quiet;
  quiet.concurrency = 1;
  quiet.requests = 10;
  quiet.ok = 10;
  LevelStats failing;
  failing.concurrency = 8;
  failing.requests = 5;
  failing.errors = 5;
  failing.warmup_requests = 2;
  failing.warmup_errors = 2;
  failing.first_errors = {{"INVALID_ARGUMENT", 6, "observation.prompt needs 70 tokens"},
                          {"UNAVAILABLE", 1, "server gone"}};
  EXPECT_EQ(FirstErrorsText({quiet}), "");
  EXPECT_EQ(FirstErrorsText({quiet, failing}),
            "concurrency 8:\n"
            "  INVALID_ARGUMENT (6 requests): observation.prompt needs 70 tokens\n"
            "  UNAVAILABLE (1 request): server gone\n");
  const nlohmann::ordered_json j = LevelJson(failing);
  EXPECT_EQ(j["first_errors"]["INVALID_ARGUMENT"]["count"], 6);
  EXPECT_EQ(j["first_errors"]["UNAVAILABLE"]["message"], "server gone");
  EXPECT_TRUE(LevelJson(quiet)["first_errors"].empty());
}

TEST(LoadFirstErrorsTest, ARunFailsOnlyWhenNoRequestSucceeded) {
  LevelStats failing;
  failing.requests = 5;
  failing.errors = 5;
  failing.warmup_requests = 2;
  failing.warmup_errors = 2;
  EXPECT_TRUE(EveryRequestFailed({failing}));
  LevelStats warm_ok = failing;
  warm_ok.warmup_errors = 1;  // one warm-up request succeeded
  EXPECT_FALSE(EveryRequestFailed({warm_ok}));
  LevelStats some_ok;
  some_ok.requests = 5;
  some_ok.ok = 1;
  EXPECT_FALSE(EveryRequestFailed({failing, some_ok}));
  EXPECT_FALSE(EveryRequestFailed({LevelStats{}}));  // nothing sent is not a failed run
}

TEST(LoadUtcNowTest, IsIso8601) {
  const std::string now = UtcNowIso8601();
  ASSERT_EQ(now.size(), 20u);
  EXPECT_EQ(now[4], '-');
  EXPECT_EQ(now[10], 'T');
  EXPECT_EQ(now.back(), 'Z');
}

}  // namespace
}  // namespace seam::load
