// Loading real exported bundles, and refusing corrupt or mismatched ones with a clear
// message instead of a crash.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "server/runtime/cpu_settings.h"
#include "server/runtime/file_checksum.h"
#include "server/runtime/model_bundle.h"
#include "server/runtime/torchscript_modules.h"
#include "tests/integration/test_data.h"

namespace seam {
namespace {

using testing::ScratchBundle;
using testing::TestDataPath;

// Rewrites manifest.json through `edit` (checksums of the modules stay valid).
template <typename Edit>
void EditManifest(const ScratchBundle& bundle, Edit edit) {
  nlohmann::json j = nlohmann::json::parse(bundle.Read("manifest.json"));
  edit(j);
  bundle.Write("manifest.json", j.dump(2));
}

// Replaces a module file and updates its checksum, so the load reaches the module itself.
void ReplaceModule(const ScratchBundle& bundle, const std::string& file, const std::string& bytes) {
  bundle.Write(file, bytes);
  auto sha = Sha256OfFile(bundle.file(file));
  ASSERT_TRUE(sha.ok());
  EditManifest(bundle, [&](nlohmann::json& j) {
    for (auto& [part, entry] : j["files"].items()) {
      if (!entry.is_null() && entry["path"] == file) entry["sha256"] = *sha;
    }
  });
}

Status LoadStatus(const std::string& dir, BundleLoadOptions options = {}) {
  auto loaded = ModelBundle::Load(dir, options);
  return loaded.ok() ? Status::Ok() : loaded.status();
}

void ExpectError(const Status& status, StatusCode code, const std::string& fragment) {
  EXPECT_EQ(status.code(), code) << status.ToString();
  EXPECT_NE(status.message().find(fragment), std::string::npos) << status.ToString();
}

TEST(BundleLoadingTest, LoadsTinyBundleAndEncodesAnObservation) {
  auto bundle = ModelBundle::Load(TestDataPath("tiny"));
  ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
  const BundleManifest& m = (*bundle)->manifest();
  EXPECT_EQ(m.config, "tiny");
  ASSERT_NE((*bundle)->prefix_encoder(), nullptr);
  auto cache = (*bundle)->prefix_encoder()->Encode((*bundle)->ZeroObservation(2));
  ASSERT_TRUE(cache.ok()) << cache.status().ToString();
  EXPECT_EQ(cache->keys.sizes(), (std::vector<int64_t>{m.num_layers, 2, m.prefix_len, m.head_dim}));
}

// The expert's time conditioning is computed once per time and reused: rows sharing a time
// take the cached path, which gives forward()'s velocity; per-row times take forward().
TEST(BundleLoadingTest, ExpertCachesItsTimeConditioningPerTime) {
  auto bundle = ModelBundle::Load(TestDataPath("tiny"));
  ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
  const auto* expert = dynamic_cast<const TorchScriptActionExpert*>(&(*bundle)->expert());
  ASSERT_NE(expert, nullptr);
  ASSERT_TRUE(expert->caches_conditioning()) << "the exporter's expert.pt has conditioning()";
  const size_t before = expert->cached_times();  // the load's dry run may have used one
  torch::manual_seed(5);
  ObservationBatch obs = (*bundle)->ZeroObservation(3);
  obs.images = torch::rand_like(obs.images) * 2 - 1;
  auto cache = (*bundle)->prefix_encoder()->Encode(obs);
  ASSERT_TRUE(cache.ok()) << cache.status().ToString();
  const auto& m = (*bundle)->manifest();
  const at::Tensor x = torch::randn({3, m.horizon, m.action_dim});
  const at::Tensor t = torch::full({3}, 0.37f);
  auto cached = expert->Velocity(x, t, *cache);
  auto again = expert->Velocity(x, t, *cache);
  ASSERT_TRUE(cached.ok() && again.ok()) << cached.status().ToString();
  EXPECT_EQ(expert->cached_times(), before + 1);
  EXPECT_TRUE(torch::equal(*cached, *again));
  auto direct = expert->module().Forward({x, t, cache->keys, cache->values, cache->mask});
  ASSERT_TRUE(direct.ok()) << direct.status().ToString();
  EXPECT_LT((*cached - direct->toTensor()).abs().max().item<double>(), 1e-6);
  const at::Tensor mixed = torch::tensor({0.37f, 0.5f, 0.9f});
  auto per_row = expert->Velocity(x, mixed, *cache);
  ASSERT_TRUE(per_row.ok());
  EXPECT_EQ(expert->cached_times(), before + 1) << "per-row times are not cached";
  EXPECT_LT((per_row->select(0, 0) - cached->select(0, 0)).abs().max().item<double>(), 1e-6);
}

// A bf16 bundle (GPU weights, fp32 norms) keeps float32 inputs and outputs, so the runtime
// serves it unchanged; on the same inputs it agrees with the fp32 bundle to bf16 precision
// and is not simply the same numbers (the weights really are bf16).
TEST(BundleLoadingTest, Bfloat16BundleMatchesFloat32ToBf16Precision) {
  auto fp32 = ModelBundle::Load(TestDataPath("tiny"));
  auto bf16 = ModelBundle::Load(TestDataPath("tiny_bf16"));
  ASSERT_TRUE(fp32.ok() && bf16.ok()) << bf16.status().ToString();
  EXPECT_EQ((*bf16)->manifest().dtype, "bfloat16");
  torch::manual_seed(3);
  ObservationBatch obs = (*fp32)->ZeroObservation(2);
  obs.images = torch::rand_like(obs.images) * 2 - 1;
  auto cache32 = (*fp32)->prefix_encoder()->Encode(obs);
  auto cache16 = (*bf16)->prefix_encoder()->Encode(obs);
  ASSERT_TRUE(cache32.ok() && cache16.ok()) << cache16.status().ToString();
  EXPECT_EQ(cache16->keys.scalar_type(), at::kFloat);
  const auto& m = (*fp32)->manifest();
  const at::Tensor x = torch::randn({2, m.horizon, m.action_dim});
  const at::Tensor t = torch::full({2}, 0.6f);
  auto v32 = (*fp32)->expert().Velocity(x, t, *cache32);
  auto v16 = (*bf16)->expert().Velocity(x, t, *cache16);
  ASSERT_TRUE(v32.ok() && v16.ok()) << v16.status().ToString();
  EXPECT_EQ(v16->scalar_type(), at::kFloat);
  const double relative = ((*v16 - *v32).norm() / v32->norm()).item<double>();
  EXPECT_LT(relative, 3e-2);  // bf16 keeps 8 mantissa bits: ~4e-3 per rounding
  EXPECT_GT(relative, 0.0);
  const double cache_relative = ((cache16->keys - cache32->keys).norm() / cache32->keys.norm()).item<double>();
  EXPECT_LT(cache_relative, 3e-2);
}

// --compute-dtype bfloat16 casts a float32 bundle at load with the rule its bf16 export
// uses, so the two compute the same thing, bit for bit.
TEST(BundleLoadingTest, ServeTimeBfloat16EqualsTheBfloat16Export) {
  BundleLoadOptions cast;
  cast.compute_dtype = "bfloat16";
  if (!SupportsBf16(DetectCpuFeatures())) {
    ExpectError(LoadStatus(TestDataPath("tiny"), cast), StatusCode::kFailedPrecondition, "no BF16 instructions");
    GTEST_SKIP() << "this CPU has no BF16 instructions; the refusal is what was checked";
  }
  auto served = ModelBundle::Load(TestDataPath("tiny"), cast);
  auto exported = ModelBundle::Load(TestDataPath("tiny_bf16"));
  ASSERT_TRUE(served.ok() && exported.ok()) << served.status().ToString();
  EXPECT_EQ((*served)->manifest().dtype, "float32") << "the manifest says what is stored";
  EXPECT_EQ((*served)->compute_dtype(), "bfloat16");
  torch::manual_seed(5);
  ObservationBatch obs = (*served)->ZeroObservation(2);
  obs.images = torch::rand_like(obs.images) * 2 - 1;
  auto cache_served = (*served)->prefix_encoder()->Encode(obs);
  auto cache_exported = (*exported)->prefix_encoder()->Encode(obs);
  ASSERT_TRUE(cache_served.ok() && cache_exported.ok());
  EXPECT_TRUE(torch::equal(cache_served->keys, cache_exported->keys));
  EXPECT_TRUE(torch::equal(cache_served->values, cache_exported->values));
  const auto& m = (*served)->manifest();
  const at::Tensor x = torch::randn({2, m.horizon, m.action_dim});
  const at::Tensor t = torch::full({2}, 0.4f);
  auto v_served = (*served)->expert().Velocity(x, t, *cache_served);
  auto v_exported = (*exported)->expert().Velocity(x, t, *cache_exported);
  ASSERT_TRUE(v_served.ok() && v_exported.ok());
  EXPECT_TRUE(torch::equal(*v_served, *v_exported));
}

TEST(BundleLoadingTest, ComputeDtypeRefusals) {
  BundleLoadOptions widen;
  widen.compute_dtype = "float32";
  ExpectError(LoadStatus(TestDataPath("tiny_bf16"), widen), StatusCode::kInvalidArgument, "cannot be widened");
  BundleLoadOptions unknown;
  unknown.compute_dtype = "float16";
  ExpectError(LoadStatus(TestDataPath("tiny"), unknown), StatusCode::kInvalidArgument, "float32 or bfloat16");
}

TEST(BundleLoadingTest, KeepsOpenpisFloat32Set) {
  EXPECT_TRUE(KeepsFloat32("language_model.layers.0.input_layernorm.weight"));
  EXPECT_TRUE(KeepsFloat32("vision_tower.embeddings.patch_embedding.weight"));
  EXPECT_TRUE(KeepsFloat32("vision_tower.embeddings.position_embedding.weight"));
  EXPECT_TRUE(KeepsFloat32("action_in_proj.weight"));
  EXPECT_TRUE(KeepsFloat32("time_mlp_out.bias"));
  EXPECT_FALSE(KeepsFloat32("language_model.layers.0.mlp.gate_proj.weight"));
  EXPECT_FALSE(KeepsFloat32("gemma_expert.layers.1.self_attn.q_proj.weight"));
  EXPECT_FALSE(KeepsFloat32("gemma_expert.action_in_proj.weight")) << "only the top-level projections";
}

TEST(BundleLoadingTest, MissingDirectoryOrManifestIsNotFound) {
  ExpectError(LoadStatus("/nonexistent/seam_bundle"), StatusCode::kNotFound, "manifest.json");
}

TEST(BundleLoadingTest, MissingModuleFileIsNotFound) {
  ScratchBundle bundle("tiny", "missing_expert");
  std::filesystem::remove(bundle.file("expert.pt"));
  ExpectError(LoadStatus(bundle.path()), StatusCode::kNotFound, "expert.pt");
}

TEST(BundleLoadingTest, FlippedByteFailsTheChecksum) {
  ScratchBundle bundle("tiny", "flipped");
  std::string bytes = bundle.Read("expert.pt");
  bytes[bytes.size() / 2] ^= 0x5A;
  bundle.Write("expert.pt", bytes);
  ExpectError(LoadStatus(bundle.path()), StatusCode::kDataLoss, "files.expert.sha256");
}

TEST(BundleLoadingTest, GarbageModuleWithValidChecksumIsDataLoss) {
  ScratchBundle bundle("tiny", "garbage");
  ReplaceModule(bundle, "expert.pt", "this is not a TorchScript archive");
  ExpectError(LoadStatus(bundle.path()), StatusCode::kDataLoss, "cannot load TorchScript module");
}

TEST(BundleLoadingTest, ManifestDisagreeingWithModuleNamesTheField) {
  ScratchBundle bundle("tiny", "horizon");
  EditManifest(bundle, [](nlohmann::json& j) { j["horizon"] = 40; });
  ExpectError(LoadStatus(bundle.path()), StatusCode::kInvalidArgument,
              "manifest field 'horizon' is 40 but expert.pt says horizon = 50");
}

TEST(BundleLoadingTest, PrefixLengthMismatchIsRefused) {
  ScratchBundle bundle("tiny", "prefix_len");
  EditManifest(bundle, [](nlohmann::json& j) { j["prefix_len"] = j["prefix_len"].get<int>() + 1; });
  ExpectError(LoadStatus(bundle.path()), StatusCode::kInvalidArgument, "manifest field 'prefix_len'");
}

TEST(BundleLoadingTest, UnknownManifestVersionIsRefused) {
  ScratchBundle bundle("tiny", "version");
  EditManifest(bundle, [](nlohmann::json& j) { j["format_version"] = 2; });
  ExpectError(LoadStatus(bundle.path()), StatusCode::kInvalidArgument, "'format_version' is 2");
}

TEST(BundleLoadingTest, ModuleThatThrowsGivesItsMessage) {
  ExpectError(LoadStatus(TestDataPath("tiny_fault_raise")), StatusCode::kInternal, "injected fault");
}

TEST(BundleLoadingTest, ModuleWithWrongOutputShapeIsRefused) {
  ExpectError(LoadStatus(TestDataPath("tiny_fault_shape")), StatusCode::kInternal,
              "returned velocity of shape [1, 49, 32]");
}

TEST(BundleLoadingTest, ExpertOnlyBundleNeedsOptIn) {
  ExpectError(LoadStatus(TestDataPath("tiny_expert_only")), StatusCode::kFailedPrecondition, "files.prefix");
  BundleLoadOptions options;
  options.require_prefix = false;
  auto bundle = ModelBundle::Load(TestDataPath("tiny_expert_only"), options);
  ASSERT_TRUE(bundle.ok()) << bundle.status().ToString();
  EXPECT_EQ((*bundle)->prefix_encoder(), nullptr);
}

TEST(BundleLoadingTest, UnavailableDeviceIsRefused) {
  BundleLoadOptions options;
  options.device = "tpu";
  ExpectError(LoadStatus(TestDataPath("tiny"), options), StatusCode::kInvalidArgument, "device 'tpu'");
  if (!torch::cuda::is_available()) {
    options.device = "cuda";
    ExpectError(LoadStatus(TestDataPath("tiny"), options), StatusCode::kFailedPrecondition, "no CUDA");
  }
}

}  // namespace
}  // namespace seam
