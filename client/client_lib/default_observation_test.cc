#include "client/client_lib/default_observation.h"

#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "client/client_lib/tensor_codec.h"

namespace seam {
namespace {

seam::v1::ModelMetadata Metadata() {
  seam::v1::ModelMetadata m;
  m.add_cameras("base_0_rgb");
  m.add_cameras("left_wrist_0_rgb");
  m.set_image_size(16);
  m.set_state_dim(4);
  m.set_max_tokens(52);
  return m;
}

TEST(DefaultPromptTest, TheFirstExamplePromptElseTheFallback) {
  seam::v1::ModelMetadata m = Metadata();
  EXPECT_EQ(DefaultPrompt(m), kFallbackPrompt);
  m.add_example_prompts("reach past pillar");
  m.add_example_prompts("carry past block");
  EXPECT_EQ(DefaultPrompt(m), "reach past pillar");
}

TEST(SyntheticObservationTest, FollowsTheMetadata) {
  seam::v1::ModelMetadata m = Metadata();
  m.add_example_prompts("reach past pillar");
  Result<seam::v1::Observation> obs = SyntheticObservation(m);
  ASSERT_TRUE(obs.ok()) << obs.status().ToString();
  EXPECT_EQ(obs->prompt(), "reach past pillar");
  ASSERT_EQ(obs->images_size(), 2);
  EXPECT_EQ(obs->images(1).camera(), "left_wrist_0_rgb");
  EXPECT_EQ(obs->images(0).pixels().shape(0), 16);
  EXPECT_EQ(obs->images(0).pixels().shape(1), 16);
  EXPECT_EQ(obs->images(0).pixels().data().size(), 16u * 16u * 3u);
  Result<std::vector<float>> state = ReadFloatTensor(obs->state(), "state");
  ASSERT_TRUE(state.ok());
  EXPECT_EQ(*state, std::vector<float>(4, 0.0f));

  SyntheticObservationOptions options;
  options.image_size = 32;
  options.max_cameras = 1;
  options.prompt = "mine";
  options.state_value = 0.5f;
  obs = SyntheticObservation(m, options);
  ASSERT_TRUE(obs.ok());
  EXPECT_EQ(obs->prompt(), "mine");
  ASSERT_EQ(obs->images_size(), 1);
  EXPECT_EQ(obs->images(0).pixels().shape(0), 32);
  EXPECT_EQ(ReadFloatTensor(obs->state(), "state")->front(), 0.5f);
}

TEST(SyntheticObservationTest, AModelWithoutAnImageSizeNeedsOne) {
  seam::v1::ModelMetadata m = Metadata();
  m.set_image_size(0);
  Result<seam::v1::Observation> obs = SyntheticObservation(m);
  ASSERT_FALSE(obs.ok());
  EXPECT_EQ(obs.status().code(), StatusCode::kInvalidArgument);
  SyntheticObservationOptions options;
  options.image_size = 8;
  EXPECT_TRUE(SyntheticObservation(m, options).ok());
}

TEST(ErrorDigestTest, KeepsTheFirstMessageOfEachCodeAndCountsAll) {
  ErrorDigest digest;
  digest.Record(Status::Ok());
  digest.Record(UnavailableError("server gone"));
  digest.Record(InvalidArgumentError("observation.prompt needs 70 tokens"));
  digest.Record(InvalidArgumentError("a later one"));
  EXPECT_EQ(digest.total(), 3);
  const std::vector<std::string> lines = digest.Lines();
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0], "INVALID_ARGUMENT (2 requests): observation.prompt needs 70 tokens");
  EXPECT_EQ(lines[1], "UNAVAILABLE (1 request): server gone");

  ErrorDigest other;
  other.Record(InvalidArgumentError("not kept: this code was seen first elsewhere"));
  other.Record(DeadlineExceededError("slow"));
  digest.Merge(other);
  const std::vector<ErrorDigest::Entry> entries = digest.Entries();
  ASSERT_EQ(entries.size(), 3u);
  EXPECT_EQ(entries[0].count, 3);
  EXPECT_EQ(entries[0].first_message, "observation.prompt needs 70 tokens");
  EXPECT_EQ(entries[1].code, StatusCode::kDeadlineExceeded);
}

TEST(ErrorDigestTest, CountsFromManyThreads) {
  ErrorDigest digest;
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&digest] {
      for (int i = 0; i < 500; ++i) digest.Record(ResourceExhaustedError("queue full"));
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(digest.total(), 2000);
}

}  // namespace
}  // namespace seam
