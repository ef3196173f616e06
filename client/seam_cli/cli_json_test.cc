#include "client/seam_cli/cli_json.h"

#include <cstdio>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "client/client_lib/tensor_codec.h"

namespace seam {
namespace {

using nlohmann::json;

class TempDir {
 public:
  TempDir() {
    char pattern[] = "/tmp/seam_cli_test_XXXXXX";
    path_ = mkdtemp(pattern);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string Write(const std::string& name, const std::string& bytes) const {
    const std::string file = path_ + "/" + name;
    std::ofstream(file, std::ios::binary) << bytes;
    return file;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

const std::string kPngBytes = std::string("\x89PNG\r\n\x1a\n", 8) + "rest-of-file";

TEST(Base64Test, RoundTripsEveryLength) {
  std::string bytes;
  for (int n = 0; n < 10; ++n) {
    const std::string encoded = Base64Encode(bytes);
    EXPECT_EQ(encoded.size() % 4, 0u);
    auto decoded = Base64Decode(encoded, "x");
    ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
    EXPECT_EQ(*decoded, bytes);
    bytes.push_back(static_cast<char>(0xf0 + n));
  }
}

TEST(Base64Test, KnownVectorsAndErrors) {
  EXPECT_EQ(Base64Encode("Man"), "TWFu");
  EXPECT_EQ(Base64Encode("Ma"), "TWE=");
  EXPECT_EQ(*Base64Decode("TW\nE=", "x"), "Ma");
  EXPECT_EQ(*Base64Decode("TWE", "x"), "Ma");  // padding optional
  auto bad = Base64Decode("TW?u", "images[0].rgb_base64");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("images[0].rgb_base64"), std::string::npos);
  EXPECT_FALSE(Base64Decode("TWFuT", "x").ok());  // truncated
  EXPECT_FALSE(Base64Decode("TW=Fu", "x").ok());  // data after padding
}

TEST(ObservationJsonTest, BuildsPromptStateAndBothImageKinds) {
  TempDir dir;
  dir.Write("cam.png", kPngBytes);
  const std::string rgb(2 * 3 * 3, '\x07');
  const json observation = {
      {"prompt", "pick up the cube"},
      {"state", {0.5, -1.0, 2.0}},
      {"images",
       {{{"camera", "base_0_rgb"}, {"file", "cam.png"}},
        {{"camera", "left_wrist_0_rgb"}, {"width", 3}, {"height", 2}, {"rgb_base64", Base64Encode(rgb)}}}},
  };
  auto built = ObservationFromJson(observation, dir.path());
  ASSERT_TRUE(built.ok()) << built.status().ToString();
  EXPECT_EQ(built->prompt(), "pick up the cube");
  auto state = ReadFloatTensor(built->state(), "state", {3});
  ASSERT_TRUE(state.ok());
  EXPECT_EQ(*state, (std::vector<float>{0.5f, -1.0f, 2.0f}));
  ASSERT_EQ(built->images_size(), 2);
  EXPECT_EQ(built->images(0).camera(), "base_0_rgb");
  EXPECT_EQ(built->images(0).encoded(), kPngBytes);
  EXPECT_TRUE(built->images(1).has_pixels());
  EXPECT_EQ(ShapeOf(built->images(1).pixels()), (std::vector<int64_t>{2, 3, 3}));
  EXPECT_EQ(built->images(1).pixels().data(), rgb);
}

TEST(ObservationJsonTest, ErrorsNameThePath) {
  TempDir dir;
  dir.Write("notes.txt", "hello");
  struct Case {
    json observation;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {json::array(), "expected a JSON object"},
      {{{"promt", "x"}}, "unknown key 'promt'"},
      {{{"state", {1, "a"}}}, "observation.state[1]"},
      {{{"images", {{{"file", "x.png"}}}}}, "images[0].camera"},
      {{{"images", {{{"camera", "c"}}}}}, "exactly one of"},
      {{{"images", {{{"camera", "c"}, {"file", "missing.png"}}}}}, "images[0].file"},
      {{{"images", {{{"camera", "c"}, {"file", "notes.txt"}}}}}, "not a PNG or JPEG"},
      {{{"images", {{{"camera", "c"}, {"width", 0}, {"height", 1}, {"rgb_base64", ""}}}}}, "images[0].width"},
      {{{"images", {{{"camera", "c"}, {"width", 2}, {"height", 2}, {"rgb_base64", "AAAA"}}}}},
       "3 bytes for an RGB image"},
  };
  for (const Case& c : cases) {
    auto built = ObservationFromJson(c.observation, dir.path());
    ASSERT_FALSE(built.ok()) << c.expected;
    EXPECT_NE(built.status().message().find(c.expected), std::string::npos) << built.status().ToString();
  }
}

TEST(TailJsonTest, TakesRowsOrInferOutputAndDropsExecutedRows) {
  auto plain = TailFromJson(json{{1, 2}, {3, 4}, {5, 6}}, 0);
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(ShapeOf(*plain), (std::vector<int64_t>{3, 2}));

  const json printed = {{"chunk_id", 3}, {"actions", {{1, 2}, {3, 4}, {5, 6}}}};
  auto skipped = TailFromJson(printed, 2);
  ASSERT_TRUE(skipped.ok());
  auto values = ReadFloatTensor(*skipped, "tail", {1, 2});
  ASSERT_TRUE(values.ok());
  EXPECT_EQ(*values, (std::vector<float>{5, 6}));

  EXPECT_FALSE(TailFromJson(printed, 3).ok());
  auto ragged = TailFromJson(json{{1, 2}, {3}}, 0);
  ASSERT_FALSE(ragged.ok());
  EXPECT_NE(ragged.status().message().find("tail[1]"), std::string::npos);
  EXPECT_FALSE(TailFromJson(json{{"x", 1}}, 0).ok());
}

TEST(ResponseJsonTest, PrintsActionsAsRowsWithTimingAndGuidance) {
  seam::v1::InferResponse response;
  *response.mutable_actions() = *MakeFloatTensor(std::vector<float>{1, 2, 3, 4}, {2, 2}, "a");
  response.set_chunk_id(9);
  response.set_seed(5);
  response.mutable_guidance()->set_requested(seam::v1::GUIDANCE_METHOD_SEAM);
  response.mutable_guidance()->set_applied(seam::v1::GUIDANCE_METHOD_NONE);
  response.mutable_guidance()->set_skipped_reason("no previous tail");
  response.mutable_timing()->set_total_us(1500);
  response.set_model_name("bifurcation");
  response.set_model_version(13);
  auto json_out = ResponseToJson(response, 2000);
  ASSERT_TRUE(json_out.ok());
  EXPECT_EQ((*json_out)["model_name"], "bifurcation");
  EXPECT_EQ((*json_out)["model_version"], 13);
  EXPECT_EQ((*json_out)["actions"], (json{{1.0, 2.0}, {3.0, 4.0}}));
  EXPECT_EQ((*json_out)["shape"], (json{2, 2}));
  EXPECT_EQ((*json_out)["chunk_id"], 9);
  EXPECT_EQ((*json_out)["guidance"]["requested"], "seam");
  EXPECT_EQ((*json_out)["guidance"]["applied"], "baseline");
  EXPECT_EQ((*json_out)["guidance"]["skipped_reason"], "no previous tail");
  EXPECT_EQ((*json_out)["timing"]["total_us"], 1500);
  EXPECT_EQ((*json_out)["timing"]["client_round_trip_us"], 2000);

  // The tail format accepts what infer prints.
  auto tail = TailFromJson(*json_out, 1);
  ASSERT_TRUE(tail.ok());
  EXPECT_EQ(ShapeOf(*tail), (std::vector<int64_t>{1, 2}));
}

TEST(MetadataJsonTest, UsesProtoFieldNamesAndPrintsDefaults) {
  seam::v1::ModelMetadata metadata;
  metadata.set_model_name("pi05-small");
  metadata.set_horizon(50);
  metadata.add_cameras("base_0_rgb");
  auto json_out = MetadataToJson(metadata);
  ASSERT_TRUE(json_out.ok());
  EXPECT_EQ((*json_out)["model_name"], "pi05-small");
  EXPECT_EQ((*json_out)["horizon"], 50);
  EXPECT_EQ((*json_out)["real_action_dim"], 0);  // defaults are printed
  EXPECT_EQ((*json_out)["cameras"], (json{"base_0_rgb"}));
}

seam::v1::ModelVersionStatus VersionStatus(const std::string& name, int64_t version,
                                           seam::v1::ModelVersionState state) {
  seam::v1::ModelVersionStatus status;
  status.set_model_name(name);
  status.set_version(version);
  status.set_state(state);
  status.set_path("/repo/" + name + "/" + std::to_string(version));
  return status;
}

TEST(ModelsJsonTest, ListPrintsEveryVersionWithNumbersAndTheBudget) {
  seam::v1::ListModelsResponse response;
  seam::v1::ModelVersionStatus* ready = response.add_models();
  *ready = VersionStatus("bifurcation", 12, seam::v1::MODEL_VERSION_STATE_READY);
  ready->add_labels("stable");
  ready->set_is_default(true);
  // Above 2^53 would lose digits as a double; a byte count this size must stay exact.
  ready->set_estimated_bytes(int64_t{9007199254740993});
  seam::v1::ModelVersionStatus* failed = response.add_models();
  *failed = VersionStatus("bifurcation", 13, seam::v1::MODEL_VERSION_STATE_FAILED);
  failed->set_message("expert.pt: checksum mismatch");
  *response.add_models() = VersionStatus("pi05-libero", 1, seam::v1::MODEL_VERSION_STATE_LOADING);
  response.set_memory_budget_bytes(4096);
  response.set_memory_used_bytes(5000);

  const json out = ListModelsToJson(response);
  ASSERT_EQ(out["models"].size(), 3u);
  const json& first = out["models"][0];
  EXPECT_EQ(first["model_name"], "bifurcation");
  EXPECT_TRUE(first["version"].is_number_integer());  // not protobuf JSON's "12"
  EXPECT_EQ(first["version"], 12);
  EXPECT_EQ(first["state"], "READY");
  EXPECT_EQ(first["labels"], (json{"stable"}));
  EXPECT_EQ(first["is_default"], true);
  EXPECT_EQ(first["estimated_bytes"].get<int64_t>(), int64_t{9007199254740993});
  EXPECT_EQ(first["path"], "/repo/bifurcation/12");
  EXPECT_EQ(first["message"], "");
  EXPECT_EQ(out["models"][1]["state"], "FAILED");
  EXPECT_EQ(out["models"][1]["message"], "expert.pt: checksum mismatch");
  EXPECT_EQ(out["models"][1]["labels"], json::array());
  EXPECT_EQ(out["models"][2]["model_name"], "pi05-libero");  // the server's order is kept
  EXPECT_EQ(out["models"][2]["state"], "LOADING");
  EXPECT_EQ(out["budget"]["memory_budget_bytes"], 4096);
  EXPECT_EQ(out["budget"]["memory_used_bytes"], 5000);
  EXPECT_EQ(out["budget"]["memory_free_bytes"], -904);  // over budget shows as negative

  // The printed text parses back to the same numbers.
  const json reparsed = json::parse(out.dump(2));
  EXPECT_EQ(reparsed["models"][0]["estimated_bytes"].get<int64_t>(), int64_t{9007199254740993});
}

TEST(ModelsJsonTest, NoBudgetIsNullFreeBytesAndAnEmptyListIsAnArray) {
  seam::v1::ListModelsResponse response;
  response.set_memory_used_bytes(100);
  const json out = ListModelsToJson(response);
  EXPECT_EQ(out["models"], json::array());
  EXPECT_EQ(out["budget"]["memory_budget_bytes"], 0);
  EXPECT_EQ(out["budget"]["memory_used_bytes"], 100);
  EXPECT_TRUE(out["budget"]["memory_free_bytes"].is_null());
}

TEST(ModelsJsonTest, StateNamesAndReload) {
  EXPECT_EQ(ModelVersionStateName(seam::v1::MODEL_VERSION_STATE_UNLOADING), "UNLOADING");
  EXPECT_EQ(ModelVersionStateName(seam::v1::MODEL_VERSION_STATE_UNSPECIFIED), "UNSPECIFIED");
  EXPECT_EQ(ModelVersionStateName(static_cast<seam::v1::ModelVersionState>(42)), "UNSPECIFIED");
  seam::v1::ReloadRepositoryResponse reload;
  *reload.add_models() = VersionStatus("bifurcation", 14, seam::v1::MODEL_VERSION_STATE_LOADING);
  reload.add_skipped("bifurcation/015: leading zero");
  const json out = ReloadRepositoryToJson(reload);
  ASSERT_EQ(out["models"].size(), 1u);
  EXPECT_EQ(out["models"][0]["version"], 14);
  EXPECT_EQ(out["skipped"], (json{"bifurcation/015: leading zero"}));
}

TEST(GuidanceMethodTest, NamesRoundTrip) {
  EXPECT_EQ(*ParseGuidanceMethod("baseline"), seam::v1::GUIDANCE_METHOD_NONE);
  EXPECT_EQ(*ParseGuidanceMethod("seam"), seam::v1::GUIDANCE_METHOD_SEAM);
  EXPECT_EQ(*ParseGuidanceMethod("default"), seam::v1::GUIDANCE_METHOD_UNSPECIFIED);
  EXPECT_FALSE(ParseGuidanceMethod("rtc").ok());
  EXPECT_EQ(GuidanceMethodName(seam::v1::GUIDANCE_METHOD_SEAM), "seam");
}

TEST(ReadJsonFileTest, ReportsMissingAndInvalidFiles) {
  TempDir dir;
  EXPECT_EQ(ReadJsonFile(dir.path() + "/missing.json").status().code(), StatusCode::kNotFound);
  const std::string bad = dir.Write("bad.json", "{\"prompt\": ");
  auto parsed = ReadJsonFile(bad);
  ASSERT_FALSE(parsed.ok());
  EXPECT_EQ(parsed.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(parsed.status().message().find("bad.json"), std::string::npos);
}

}  // namespace
}  // namespace seam
