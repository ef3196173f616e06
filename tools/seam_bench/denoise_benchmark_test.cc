#include "tools/seam_bench/denoise_benchmark.h"

#include <gtest/gtest.h>

#include "tests/testing/analytic_experts.h"

namespace seam {
namespace {

constexpr ExpertShape kShape{50, 8};
constexpr ChunkGeometry kGeometry{50, 8, 7};

TEST(DenoiseBenchmarkTest, ReportsEveryMethodWithBaselineAsDenominator) {
  testing::AffineVelocityField field(kShape, -0.5f, 0.1f);
  DenoiseBenchmarkOptions options;
  options.methods = {"seam"};
  options.warmup = 1;
  options.repeats = 3;
  int progress_calls = 0;
  auto report =
      RunDenoiseBenchmark(field, testing::EmptyPrefix(1), kGeometry, options, [&](int, int total, const std::string&) {
        ++progress_calls;
        EXPECT_EQ(total, 4);
      });
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  ASSERT_EQ(report->methods.size(), 2u);
  EXPECT_EQ(report->methods[0].name, "baseline");
  EXPECT_EQ(report->methods[1].name, "seam");
  EXPECT_DOUBLE_EQ(report->methods[0].d_cost, 1.0);
  EXPECT_DOUBLE_EQ(report->methods[0].extra_ms_per_step, 0.0);
  EXPECT_EQ(report->methods[1].chunk_ms.size(), 3u);
  EXPECT_GT(report->methods[1].ms_per_chunk, 0.0);
  EXPECT_NEAR(report->methods[1].ms_per_step * options.num_steps, report->methods[1].ms_per_chunk, 1e-9);
  EXPECT_EQ(report->methods[0].guidance_us_per_step, 0.0) << "the baseline runs no guidance";
  EXPECT_EQ(progress_calls, 4);
}

TEST(DenoiseBenchmarkTest, TimesEveryComparisonMethodSideBySide) {
  testing::AffineVelocityField field(kShape, -0.5f, 0.1f);
  DenoiseBenchmarkOptions options;
  options.methods = {"rtc", "rtc-nojac", "bid", "seam"};
  options.bid_candidates = 3;
  options.batch = 2;
  options.warmup = 0;
  options.repeats = 2;
  auto report = RunDenoiseBenchmark(field, testing::EmptyPrefix(2), kGeometry, options);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  ASSERT_EQ(report->methods.size(), 5u);
  const std::vector<std::string> names = {"baseline", "rtc", "rtc-nojac", "bid", "seam"};
  for (size_t i = 0; i < names.size(); ++i) {
    EXPECT_EQ(report->methods[i].name, names[i]);
    EXPECT_EQ(report->methods[i].chunk_ms.size(), 2u);
    EXPECT_EQ(report->methods[i].rows, names[i] == "bid" ? 6 : 2);
  }
  EXPECT_GT(report->methods[1].vjp_us_per_step, 0.0) << "rtc's backward passes are clocked";
  EXPECT_EQ(report->methods[2].vjp_us_per_step, 0.0) << "no backward pass without the Jacobian";
  EXPECT_EQ(report->methods[0].vjp_us_per_step, 0.0);
}

TEST(DenoiseBenchmarkTest, RejectsUnknownMethodsListingTheSupportedOnes) {
  testing::AffineVelocityField field(kShape, 0.f, 0.f);
  DenoiseBenchmarkOptions options;
  options.methods = {"magic"};
  auto report = RunDenoiseBenchmark(field, testing::EmptyPrefix(1), kGeometry, options);
  ASSERT_FALSE(report.ok());
  EXPECT_NE(report.status().message().find("unknown method 'magic' (supported: baseline, seam, rtc, rtc-nojac, bid)"),
            std::string::npos);
}

}  // namespace
}  // namespace seam
