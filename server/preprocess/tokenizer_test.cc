#include "server/preprocess/tokenizer.h"

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(ByteTokenizerTest, IdIsThreePlusTheByte) {
  const ByteTokenizer tokenizer;
  auto ids = tokenizer.Encode("ab", /*add_bos=*/true);
  ASSERT_TRUE(ids.ok());
  EXPECT_EQ(*ids, (std::vector<int64_t>{1, 3 + 'a', 3 + 'b'}));
  ids = tokenizer.Encode("ab", /*add_bos=*/false);
  ASSERT_TRUE(ids.ok());
  EXPECT_EQ(*ids, (std::vector<int64_t>{100, 101}));
  EXPECT_EQ(tokenizer.pad_id(), 0);
}

TEST(ByteTokenizerTest, EncodesUtf8BytesAndStaysBelowTheVocab) {
  const ByteTokenizer tokenizer;
  auto ids = tokenizer.Encode("\xC3\xA9\xFF\n", false);  // "é", a raw 0xFF, newline
  ASSERT_TRUE(ids.ok());
  EXPECT_EQ(*ids, (std::vector<int64_t>{3 + 0xC3, 3 + 0xA9, 258, 13}));
  for (const int64_t id : *ids) EXPECT_LT(id, ByteTokenizer::kVocabSize);
  ids = tokenizer.Encode("", true);
  ASSERT_TRUE(ids.ok());
  EXPECT_EQ(*ids, (std::vector<int64_t>{ByteTokenizer::kBosId}));
}

}  // namespace
}  // namespace seam
