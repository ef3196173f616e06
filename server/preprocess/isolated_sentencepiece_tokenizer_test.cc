// The server's SentencePiece tokenizer: the plugin's C ABI called directly (the plugin's
// source is compiled into this test, so it also runs under the sanitizers, which refuse the
// dlopen), then IsolatedSentencePieceTokenizer through the real plugin, both against
// libsentencepiece itself on a model trained in-process.
#include "server/preprocess/isolated_sentencepiece_tokenizer.h"

#include <gtest/gtest.h>
#include <sentencepiece_processor.h>
#include <sentencepiece_trainer.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <fstream>
#include <string>
#include <unordered_map>
#include <vector>

#include "server/preprocess/prompt_builder.h"
#include "server/preprocess/sentencepiece_plugin_abi.h"

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define SEAM_TEST_SANITIZER_BUILD 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define SEAM_TEST_SANITIZER_BUILD 1
#endif
#endif

#ifdef SEAM_TEST_SANITIZER_BUILD
#define SEAM_SKIP_WITHOUT_PLUGIN() GTEST_SKIP() << "sanitizer runtimes refuse RTLD_DEEPBIND"
#else
#define SEAM_SKIP_WITHOUT_PLUGIN() static_cast<void>(0)
#endif

namespace seam {
namespace {

// CTest runs each test case in its own process, possibly in parallel: every file is per-process.
std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "/seam_preprocess_" + std::to_string(::getpid()) + "_" + name;
}

// Feeds the trainer a handful of robot-task sentences from memory.
class Sentences : public sentencepiece::SentenceIterator {
 public:
  explicit Sentences(std::vector<std::string> lines) : lines_(std::move(lines)) {}
  bool done() const override { return index_ >= lines_.size(); }
  void Next() override { ++index_; }
  const std::string& value() const override { return lines_[index_]; }
  sentencepiece::util::Status status() const override { return {}; }

 private:
  std::vector<std::string> lines_;
  size_t index_ = 0;
};

std::vector<std::string> Corpus() {
  std::vector<std::string> lines = {
      "pick up the red block and put it in the bowl",
      "open the top drawer of the cabinet",
      "put the cup on the plate",
      "Task: pick up the cube, State: 128 12 255 0 77;",
      "Action: move the arm to the left",
      "close the drawer and push the blue button",
      "stack the green block on the yellow block",
  };
  std::vector<std::string> corpus;
  for (int repeat = 0; repeat < 20; ++repeat) corpus.insert(corpus.end(), lines.begin(), lines.end());
  for (int i = 0; i < 256; ++i) corpus.push_back("State: " + std::to_string(i) + ";");
  return corpus;
}

// Trains a tiny BPE model in-process (libsentencepiece_train ships with
// libsentencepiece-dev) with PaliGemma's special ids: pad 0, eos 1, bos 2, unk 3.
std::string TrainModel(const std::string& name, int bos_id) {
  std::string path = TempPath(name + ".model");
  Sentences sentences(Corpus());
  std::string model;
  const std::unordered_map<std::string, std::string> args = {{"model_type", "bpe"},
                                                             {"vocab_size", "120"},
                                                             {"pad_id", "0"},
                                                             {"eos_id", "1"},
                                                             {"bos_id", std::to_string(bos_id)},
                                                             {"unk_id", "3"},
                                                             {"character_coverage", "1.0"},
                                                             {"minloglevel", "2"},
                                                             {"num_threads", "1"}};
  const auto status = sentencepiece::SentencePieceTrainer::Train(args, &sentences, &model);
  EXPECT_TRUE(status.ok()) << status.ToString();
  std::ofstream(path, std::ios::binary) << model;
  return path;
}

// The library's own ids for `text`, BOS prepended when asked: what every path must give.
std::vector<int64_t> ReferenceIds(const std::string& model_path, const std::string& text, bool add_bos) {
  sentencepiece::SentencePieceProcessor reference;
  EXPECT_TRUE(reference.Load(model_path).ok());
  std::vector<int> pieces;
  EXPECT_TRUE(reference.Encode(text, &pieces).ok());
  std::vector<int64_t> ids;
  if (add_bos) ids.push_back(reference.bos_id());
  ids.insert(ids.end(), pieces.begin(), pieces.end());
  return ids;
}

const std::vector<std::string>& Prompts() {
  static const std::vector<std::string> prompts = {
      "Task: pick up the red cube, State: 12 255 0 128;\nAction: ", "Task: open the drawer, State: ;\nAction: ", "",
      "\xC3\xBCn\xC3\xAF"
      "code \xE2\x89\xA0 ascii"};
  return prompts;
}

class SentencePieceTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { model_path_ = new std::string(TrainModel("bpe", 2)); }
  static void TearDownTestSuite() {
    std::remove(model_path_->c_str());
    delete model_path_;
    model_path_ = nullptr;
  }
  static std::string* model_path_;
};
std::string* SentencePieceTest::model_path_ = nullptr;

// --- The plugin's C ABI, called in-process ---------------------------------------------

TEST_F(SentencePieceTest, PluginAbiLoadsEncodesAndFrees) {
  EXPECT_EQ(seam_spm_abi_version(), SEAM_SPM_ABI_VERSION);
  std::array<char, 256> error{};
  void* handle = seam_spm_load(model_path_->c_str(), error.data(), error.size());
  ASSERT_NE(handle, nullptr) << error.data();
  EXPECT_EQ(seam_spm_bos_id(handle), 2);
  EXPECT_EQ(seam_spm_piece_size(handle), 120);
  for (const std::string& text : Prompts()) {
    std::vector<int> ids(text.size() + 8);
    const long n =
        seam_spm_encode(handle, text.data(), text.size(), ids.data(), ids.size(), error.data(), error.size());
    ASSERT_GE(n, 0) << error.data();
    ids.resize(static_cast<size_t>(n));
    EXPECT_EQ(std::vector<int64_t>(ids.begin(), ids.end()), ReferenceIds(*model_path_, text, false)) << text;
  }
  seam_spm_free(handle);
}

// Too little room: the count of all ids comes back and only `capacity` are written.
TEST_F(SentencePieceTest, PluginAbiReportsTheRoomItNeeds) {
  std::array<char, 256> error{};
  void* handle = seam_spm_load(model_path_->c_str(), error.data(), error.size());
  ASSERT_NE(handle, nullptr) << error.data();
  const std::string text = Prompts().front();
  const std::vector<int64_t> expected = ReferenceIds(*model_path_, text, false);
  ASSERT_GT(expected.size(), 2u);
  std::array<int, 3> ids = {-7, -7, -7};
  const long n = seam_spm_encode(handle, text.data(), text.size(), ids.data(), 2, error.data(), error.size());
  EXPECT_EQ(n, static_cast<long>(expected.size()));
  EXPECT_EQ(ids[0], expected[0]);
  EXPECT_EQ(ids[1], expected[1]);
  EXPECT_EQ(ids[2], -7) << "wrote past the capacity";
  seam_spm_free(handle);
}

TEST(SentencePiecePluginAbiTest, LoadFailureWritesTheError) {
  std::array<char, 256> error{};
  EXPECT_EQ(seam_spm_load("/proc/self/status", error.data(), error.size()), nullptr);
  EXPECT_NE(std::string(error.data()), "");
  // A caller without an error buffer still gets null, and nothing is written.
  EXPECT_EQ(seam_spm_load("/nonexistent.model", nullptr, 0), nullptr);
}

// --- IsolatedSentencePieceTokenizer through the dlopened plugin ------------------------

TEST_F(SentencePieceTest, LoadsATrainedModel) {
  SEAM_SKIP_WITHOUT_PLUGIN();
  auto tokenizer = IsolatedSentencePieceTokenizer::Load(*model_path_);
  ASSERT_TRUE(tokenizer.ok()) << tokenizer.status().ToString();
  EXPECT_EQ((*tokenizer)->bos_id(), 2);
  EXPECT_EQ((*tokenizer)->pad_id(), 0);
  EXPECT_EQ((*tokenizer)->vocab_size(), 120);
  EXPECT_NE(IsolatedSentencePieceTokenizer::PluginPath().find("libseam_sentencepiece_plugin.so"), std::string::npos);
}

TEST_F(SentencePieceTest, EncodeMatchesTheLibraryAndDecodesBack) {
  SEAM_SKIP_WITHOUT_PLUGIN();
  auto tokenizer = IsolatedSentencePieceTokenizer::Load(*model_path_);
  ASSERT_TRUE(tokenizer.ok()) << tokenizer.status().ToString();
  const std::string text = "pick up the red cube, State: 12 255;\nAction: ";
  auto with_bos = (*tokenizer)->Encode(text, true);
  auto without_bos = (*tokenizer)->Encode(text, false);
  ASSERT_TRUE(with_bos.ok() && without_bos.ok());
  ASSERT_FALSE(without_bos->empty());
  EXPECT_EQ(with_bos->front(), 2);
  EXPECT_EQ(std::vector<int64_t>(with_bos->begin() + 1, with_bos->end()), *without_bos);
  EXPECT_EQ(*with_bos, ReferenceIds(*model_path_, text, true));

  sentencepiece::SentencePieceProcessor reference;
  ASSERT_TRUE(reference.Load(*model_path_).ok());
  std::string decoded;
  ASSERT_TRUE(reference.Decode(std::vector<int>(without_bos->begin(), without_bos->end()), &decoded).ok());
  // The default nmt_nfkc normalization folds "\n" to a space; everything else survives.
  EXPECT_EQ(decoded, "pick up the red cube, State: 12 255; Action:");
  for (const int64_t id : *with_bos) {
    EXPECT_GE(id, 0);
    EXPECT_LT(id, 120);
  }
}

// Prompts with discretized states, an empty one and non-ASCII text (the plugin's process
// isolation from gRPC's protobuf is checked by the integration tests, which load both).
TEST_F(SentencePieceTest, MatchesTheLibraryOnPrompts) {
  SEAM_SKIP_WITHOUT_PLUGIN();
  auto tokenizer = IsolatedSentencePieceTokenizer::Load(*model_path_);
  ASSERT_TRUE(tokenizer.ok()) << tokenizer.status().ToString();
  for (const std::string& text : Prompts()) {
    auto ids = (*tokenizer)->Encode(text, true);
    ASSERT_TRUE(ids.ok()) << text;
    EXPECT_EQ(*ids, ReferenceIds(*model_path_, text, true)) << text;
  }
}

TEST_F(SentencePieceTest, DrivesThePromptBuilder) {
  SEAM_SKIP_WITHOUT_PLUGIN();
  auto tokenizer = IsolatedSentencePieceTokenizer::Load(*model_path_);
  ASSERT_TRUE(tokenizer.ok()) << tokenizer.status().ToString();
  std::shared_ptr<const Tokenizer> shared = std::move(tokenizer).value();
  auto builder = PromptBuilder::Create(shared, StateInput::kDiscreteInPrompt, 64);
  ASSERT_TRUE(builder.ok());
  auto prompt = builder->Build("  put_the cup on the plate ", {0.0f, -1.0f});
  ASSERT_TRUE(prompt.ok()) << prompt.status().ToString();
  const std::vector<int64_t> expected =
      ReferenceIds(*model_path_, "Task: put the cup on the plate, State: 128 0;\nAction: ", true);
  ASSERT_EQ(prompt->num_tokens, static_cast<int>(expected.size()));
  EXPECT_EQ(std::vector<int64_t>(prompt->tokens.begin(), prompt->tokens.begin() + prompt->num_tokens), expected);
  for (size_t i = expected.size(); i < 64; ++i) {
    EXPECT_EQ(prompt->tokens[i], 0);
    EXPECT_EQ(prompt->mask[i], 0);
  }
}

// Checked before the plugin is opened, so it holds in every build.
TEST(IsolatedSentencePieceLoadTest, MissingFileIsNotFound) {
  auto tokenizer = IsolatedSentencePieceTokenizer::Load("/nonexistent/paligemma_tokenizer.model");
  ASSERT_FALSE(tokenizer.ok());
  EXPECT_EQ(tokenizer.status().code(), StatusCode::kNotFound);
  EXPECT_NE(tokenizer.status().message().find("/nonexistent/paligemma_tokenizer.model"), std::string::npos);
}

TEST(IsolatedSentencePieceLoadTest, GarbageFileIsInvalid) {
  SEAM_SKIP_WITHOUT_PLUGIN();
  const std::string path = TempPath("garbage.model");
  std::ofstream(path, std::ios::binary) << "this is not a protobuf \xFF\xFF\xFF\xFF";
  for (const std::string& garbage : {path, std::string("/proc/self/status")}) {
    auto tokenizer = IsolatedSentencePieceTokenizer::Load(garbage);
    ASSERT_FALSE(tokenizer.ok()) << garbage;
    EXPECT_EQ(tokenizer.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(tokenizer.status().message().find(garbage), std::string::npos) << tokenizer.status().message();
  }
  std::remove(path.c_str());
}

TEST(IsolatedSentencePieceLoadTest, ModelWithoutBosIsRefused) {
  SEAM_SKIP_WITHOUT_PLUGIN();
  const std::string path = TrainModel("nobos", -1);
  auto tokenizer = IsolatedSentencePieceTokenizer::Load(path);
  std::remove(path.c_str());
  ASSERT_FALSE(tokenizer.ok());
  EXPECT_EQ(tokenizer.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(tokenizer.status().message().find("no BOS"), std::string::npos) << tokenizer.status().message();
}

#ifdef SEAM_TEST_SANITIZER_BUILD
TEST_F(SentencePieceTest, SanitizerBuildsRefuseThePluginByName) {
  auto tokenizer = IsolatedSentencePieceTokenizer::Load(*model_path_);
  ASSERT_FALSE(tokenizer.ok());
  EXPECT_EQ(tokenizer.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(tokenizer.status().message().find("sanitizer"), std::string::npos) << tokenizer.status().message();
}
#endif

}  // namespace
}  // namespace seam
