// The C++ runtime against the Python reference sampler (model_export/seam_export/
// reference_sampler.py) on the tiny bundle, with the same inputs and noise.
#include <cmath>
#include <cstdio>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <torch/script.h>
#include <torch/torch.h>

#include "server/guidance/vls_guidance.h"
#include "server/runtime/euler_sampler.h"
#include "server/runtime/model_bundle.h"
#include "server/runtime/row_noise.h"
#include "tests/integration/test_data.h"

namespace seam {
namespace {

using testing::TestDataPath;
constexpr double kTolerance = 1e-5;

class ParityTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto bundle = ModelBundle::Load(TestDataPath("tiny"));
    ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
    bundle_ = std::move(bundle).value().release();
    std::ifstream in(TestDataPath("parity/parity.json"));
    ASSERT_TRUE(in) << "parity fixture missing";
    fixture_ = new nlohmann::json(nlohmann::json::parse(in));
    tensors_ = new torch::jit::Module(torch::jit::load(TestDataPath("parity/parity_tensors.pt")));
  }
  static void TearDownTestSuite() {
    delete bundle_;
    delete fixture_;
    delete tensors_;
  }

  static at::Tensor Tensor(const std::string& name) { return tensors_->attr(name).toTensor(); }

  static PrefixCache Encode() {
    ObservationBatch obs{Tensor("images"), Tensor("image_mask"), Tensor("tokens"), Tensor("token_mask")};
    auto cache = bundle_->prefix_encoder()->Encode(obs);
    EXPECT_TRUE(cache.ok()) << cache.status().ToString();
    return *cache;
  }

  // Per-row VLS guidance for one fixture case (null for baseline rows).
  static std::vector<std::unique_ptr<VlsGuidance>> GuidanceFor(const nlohmann::json& c) {
    std::vector<std::unique_ptr<VlsGuidance>> rows;
    const at::Tensor tail = Tensor("tail");
    for (int64_t b = 0; b < tail.size(0); ++b) {
      if (c["guidance"] == "none") {
        rows.push_back(nullptr);
        continue;
      }
      at::Tensor row = tail[b].contiguous();
      std::vector<float> values(row.data_ptr<float>(), row.data_ptr<float>() + row.numel());
      VlsOptions options{c["lambda"].get<double>(), c["window"].get<int>(), c["dims"].get<std::vector<int>>()};
      auto g = VlsGuidance::Create(options, bundle_->manifest().geometry(), values, static_cast<int>(row.size(0)));
      EXPECT_TRUE(g.ok()) << g.status().ToString();
      rows.push_back(std::move(g).value());
    }
    return rows;
  }

  static std::vector<const Guidance*> Pointers(const std::vector<std::unique_ptr<VlsGuidance>>& rows) {
    std::vector<const Guidance*> out;
    for (const auto& r : rows) out.push_back(r.get());
    return out;
  }

  static double MaxAbsDiff(const at::Tensor& a, const at::Tensor& b) { return (a - b).abs().max().item<double>(); }

  static ModelBundle* bundle_;
  static nlohmann::json* fixture_;
  static torch::jit::Module* tensors_;
};

ModelBundle* ParityTest::bundle_ = nullptr;
nlohmann::json* ParityTest::fixture_ = nullptr;
torch::jit::Module* ParityTest::tensors_ = nullptr;

TEST_F(ParityTest, SeededNoiseIsBitIdenticalToPython) {
  const auto seeds = (*fixture_)["seeds"].get<std::vector<uint64_t>>();
  const BundleManifest& m = bundle_->manifest();
  EXPECT_TRUE(torch::equal(BatchNoise(seeds, m.horizon, m.action_dim), Tensor("noise")));
}

TEST_F(ParityTest, PrefixCacheMatchesPython) {
  PrefixCache cache = Encode();
  EXPECT_LE(MaxAbsDiff(cache.keys, Tensor("K")), kTolerance);
  EXPECT_LE(MaxAbsDiff(cache.values, Tensor("V")), kTolerance);
  EXPECT_TRUE(torch::equal(cache.mask, Tensor("prefix_mask")));
}

TEST_F(ParityTest, EveryCaseMatchesReferenceSampler) {
  PrefixCache cache = Encode();
  EulerSampler sampler(&bundle_->expert());
  const int steps = (*fixture_)["num_steps"].get<int>();
  const auto& cases = (*fixture_)["cases"];
  ASSERT_GE(cases.size(), 5u);
  for (size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE(cases[i]["name"].get<std::string>());
    auto guidance = GuidanceFor(cases[i]);
    auto chunk = sampler.Sample(cache, Tensor("noise"), Pointers(guidance), steps);
    ASSERT_TRUE(chunk.ok()) << chunk.status().ToString();
    const at::Tensor expected = Tensor("case" + std::to_string(i) + "_chunk");
    const double diff = MaxAbsDiff(*chunk, expected);
    EXPECT_LE(diff, kTolerance);
    std::printf("  parity %-28s max abs diff %.3g\n", cases[i]["name"].get<std::string>().c_str(), diff);
    EXPECT_TRUE(torch::isfinite(*chunk).all().item<bool>());
  }
}

TEST_F(ParityTest, GuidanceActuallyMovesTheChunkTowardTheTail) {
  // Guards against a parity pass where VLS silently does nothing on both sides.
  const auto& cases = (*fixture_)["cases"];
  const at::Tensor baseline = Tensor("case0_chunk");
  ASSERT_EQ(cases[0]["guidance"], "none");
  const at::Tensor tail = Tensor("tail");
  for (size_t i = 1; i < cases.size(); ++i) {
    if (cases[i]["lambda"].get<double>() == 0.0) {
      EXPECT_TRUE(torch::equal(Tensor("case" + std::to_string(i) + "_chunk"), baseline));
      continue;
    }
    const int window = std::min<int>(cases[i]["window"].get<int>(), static_cast<int>(tail.size(1)));
    const auto dims = torch::tensor(cases[i]["dims"].get<std::vector<int64_t>>());
    auto gap = [&](const at::Tensor& chunk) {
      return (chunk.slice(1, 0, window).index_select(2, dims) - tail.slice(1, 0, window).index_select(2, dims))
          .abs()
          .mean()
          .item<double>();
    };
    EXPECT_LT(gap(Tensor("case" + std::to_string(i) + "_chunk")), gap(baseline)) << cases[i].dump();
  }
}

TEST_F(ParityTest, MixedBatchMatchesPerCaseReference) {
  // Row 0 baseline, row 1 case 1, row 2 case 2: each row must match its own case.
  PrefixCache cache = Encode();
  const auto& cases = (*fixture_)["cases"];
  auto case1 = GuidanceFor(cases[1]);
  auto case2 = GuidanceFor(cases[2]);
  std::vector<const Guidance*> mixed{nullptr, case1[1].get(), case2[2].get()};
  EulerSampler sampler(&bundle_->expert());
  auto chunk = sampler.Sample(cache, Tensor("noise"), mixed, (*fixture_)["num_steps"].get<int>());
  ASSERT_TRUE(chunk.ok()) << chunk.status().ToString();
  EXPECT_LE(MaxAbsDiff((*chunk)[0], Tensor("case0_chunk")[0]), kTolerance);
  EXPECT_LE(MaxAbsDiff((*chunk)[1], Tensor("case1_chunk")[1]), kTolerance);
  EXPECT_LE(MaxAbsDiff((*chunk)[2], Tensor("case2_chunk")[2]), kTolerance);
}

}  // namespace
}  // namespace seam
