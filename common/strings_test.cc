#include "common/strings.h"

#include <string>

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(TrimTest, StripsAsciiWhitespaceAtBothEnds) {
  EXPECT_EQ(Trim("  seam \t"), "seam");
  EXPECT_EQ(Trim("token\r\n"), "token");
  EXPECT_EQ(Trim("\f\vlambda=0.1\n"), "lambda=0.1");
  EXPECT_EQ(Trim("a b"), "a b");
  EXPECT_EQ(Trim(" inner  space "), "inner  space");
}

TEST(TrimTest, EmptyAndAllWhitespaceGiveEmpty) {
  EXPECT_EQ(Trim(""), "");
  EXPECT_EQ(Trim(" \t\r\n"), "");
}

TEST(TrimTest, ReturnsAViewIntoTheInput) {
  const std::string text = "  x  ";
  const std::string_view trimmed = Trim(text);
  EXPECT_EQ(trimmed.data(), text.data() + 2);
  EXPECT_EQ(trimmed.size(), 1u);
}

TEST(TrimTest, LeavesNonAsciiBytesAlone) {
  EXPECT_EQ(Trim(" \xC3\xA9t\xC3\xA9 "), "\xC3\xA9t\xC3\xA9");  // "été"
}

}  // namespace
}  // namespace seam
