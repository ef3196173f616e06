#include "server/preprocess/sentencepiece_tokenizer.h"

#include <gtest/gtest.h>
#include <sentencepiece_processor.h>
#include <sentencepiece_trainer.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <unordered_map>
#include <vector>

#include "server/preprocess/isolated_sentencepiece_tokenizer.h"
#include "server/preprocess/prompt_builder.h"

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
  for (int repeat = 0; repeat < 20; ++repeat)
    corpus.insert(corpus.end(), lines.begin(), lines.end());
  for (int i = 0; i < 256; ++i) corpus.push_back("State: " + std::to_string(i) + ";");
  return corpus;
}

// Trains a tiny BPE model in-process (libsentencepiece_train ships with
// libsentencepiece-dev) with PaliGemma's special ids: pad 0, eos 1, bos 2, unk 3.
std::string TrainModel(const std::string& name, int bos_id) {
  const std::string path = TempPath(name + ".model");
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

class SentencePieceTokenizerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { model_path_ = new std::string(TrainModel("bpe", 2)); }
  static void TearDownTestSuite() {
    std::remove(model_path_->c_str());
    delete model_path_;
    model_path_ = nullptr;
  }
  static std::string* model_path_;
};
std::string* SentencePieceTokenizerTest::model_path_ = nullptr;

TEST_F(SentencePieceTokenizerTest, LoadsATrainedModel) {
  auto tokenizer = SentencePieceTokenizer::Load(*model_path_);
  ASSERT_TRUE(tokenizer.ok()) << tokenizer.status().ToString();
  EXPECT_EQ((*tokenizer)->bos_id(), 2);
  EXPECT_EQ((*tokenizer)->pad_id(), 0);
  EXPECT_EQ((*tokenizer)->vocab_size(), 120);
}

TEST_F(SentencePieceTokenizerTest, EncodeMatchesTheLibraryAndDecodesBack) {
  auto tokenizer = SentencePieceTokenizer::Load(*model_path_);
  ASSERT_TRUE(tokenizer.ok());
  sentencepiece::SentencePieceProcessor reference;
  ASSERT_TRUE(reference.Load(*model_path_).ok());

  const std::string text = "pick up the red cube, State: 12 255;\nAction: ";
  auto with_bos = (*tokenizer)->Encode(text, true);
  auto without_bos = (*tokenizer)->Encode(text, false);
  ASSERT_TRUE(with_bos.ok() && without_bos.ok());
  ASSERT_FALSE(without_bos->empty());
  EXPECT_EQ(with_bos->front(), 2);
  EXPECT_EQ(std::vector<int64_t>(with_bos->begin() + 1, with_bos->end()), *without_bos);

  std::vector<int> expected;
  ASSERT_TRUE(reference.Encode(text, &expected).ok());
  std::vector<int> ids(without_bos->begin(), without_bos->end());
  EXPECT_EQ(ids, expected);
  std::string decoded;
  ASSERT_TRUE(reference.Decode(ids, &decoded).ok());
  // The default nmt_nfkc normalization folds "\n" to a space; everything else survives.
  EXPECT_EQ(decoded, "pick up the red cube, State: 12 255; Action:");
  for (const int64_t id : *with_bos) {
    EXPECT_GE(id, 0);
    EXPECT_LT(id, 120);
  }
}

// The server's plugin-loaded tokenizer against the directly linked one, on prompts with
// discretized states (the plugin's own process isolation is checked by the integration
// test, in a process that also loads gRPC's protobuf).
TEST_F(SentencePieceTokenizerTest, IsolatedPluginMatchesTheDirectTokenizer) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "sanitizer runtimes refuse RTLD_DEEPBIND";
#endif
  auto direct = SentencePieceTokenizer::Load(*model_path_);
  auto isolated = IsolatedSentencePieceTokenizer::Load(*model_path_);
  ASSERT_TRUE(direct.ok());
  ASSERT_TRUE(isolated.ok()) << isolated.status().ToString();
  EXPECT_EQ((*isolated)->bos_id(), 2);
  EXPECT_EQ((*isolated)->vocab_size(), 120);
  for (const std::string text : {"Task: pick up the red cube, State: 12 255 0 128;\nAction: ",
                                 "Task: open the drawer, State: ;\nAction: ", "", "ünïcode ≠ ascii"}) {
    auto a = (*direct)->Encode(text, true);
    auto b = (*isolated)->Encode(text, true);
    ASSERT_TRUE(a.ok() && b.ok()) << text;
    EXPECT_EQ(*a, *b) << text;
  }
  auto garbage = IsolatedSentencePieceTokenizer::Load("/proc/self/status");
  EXPECT_EQ(garbage.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(garbage.status().message().find("/proc/self/status"), std::string::npos);
  EXPECT_EQ(IsolatedSentencePieceTokenizer::Load("/nonexistent.model").status().code(), StatusCode::kNotFound);
}

TEST_F(SentencePieceTokenizerTest, DrivesThePromptBuilder) {
  auto tokenizer = SentencePieceTokenizer::Load(*model_path_);
  ASSERT_TRUE(tokenizer.ok());
  std::shared_ptr<const Tokenizer> shared = std::move(tokenizer).value();
  auto builder = PromptBuilder::Create(shared, StateInput::kDiscreteInPrompt, 64);
  ASSERT_TRUE(builder.ok());
  auto prompt = builder->Build("  put_the cup on the plate ", {0.0f, -1.0f});
  ASSERT_TRUE(prompt.ok()) << prompt.status().ToString();
  auto expected = shared->Encode("Task: put the cup on the plate, State: 128 0;\nAction: ", true);
  ASSERT_TRUE(expected.ok());
  ASSERT_EQ(prompt->num_tokens, static_cast<int>(expected->size()));
  EXPECT_EQ(
      std::vector<int64_t>(prompt->tokens.begin(), prompt->tokens.begin() + prompt->num_tokens),
      *expected);
  for (size_t i = expected->size(); i < 64; ++i) {
    EXPECT_EQ(prompt->tokens[i], 0);
    EXPECT_EQ(prompt->mask[i], 0);
  }
}

TEST(SentencePieceTokenizerLoadTest, MissingFileIsNotFound) {
  auto tokenizer = SentencePieceTokenizer::Load("/nonexistent/paligemma_tokenizer.model");
  ASSERT_FALSE(tokenizer.ok());
  EXPECT_EQ(tokenizer.status().code(), StatusCode::kNotFound);
  EXPECT_NE(tokenizer.status().message().find("/nonexistent/paligemma_tokenizer.model"),
            std::string::npos);
}

TEST(SentencePieceTokenizerLoadTest, GarbageFileIsInvalid) {
  const std::string path = TempPath("garbage.model");
  std::ofstream(path, std::ios::binary) << "this is not a protobuf \xFF\xFF\xFF\xFF";
  auto tokenizer = SentencePieceTokenizer::Load(path);
  std::remove(path.c_str());
  ASSERT_FALSE(tokenizer.ok());
  EXPECT_EQ(tokenizer.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(tokenizer.status().message().find(path), std::string::npos)
      << tokenizer.status().message();
}

TEST(SentencePieceTokenizerLoadTest, ModelWithoutBosIsRefused) {
  const std::string path = TrainModel("nobos", -1);
  auto tokenizer = SentencePieceTokenizer::Load(path);
  std::remove(path.c_str());
  ASSERT_FALSE(tokenizer.ok());
  EXPECT_EQ(tokenizer.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(tokenizer.status().message().find("no BOS"), std::string::npos)
      << tokenizer.status().message();
}

TEST(LoadTokenizerTest, ByTypeName) {
  auto byte = LoadTokenizer("byte", "");
  ASSERT_TRUE(byte.ok()) << byte.status().ToString();
  EXPECT_EQ((*byte)->Encode("a", true).value(), (std::vector<int64_t>{1, 100}));

  auto missing = LoadTokenizer("sentencepiece", "/nonexistent/tokenizer.model");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);

  auto unknown = LoadTokenizer("wordpiece", "");
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.status().message().find("\"wordpiece\""), std::string::npos);
}

}  // namespace
}  // namespace seam
