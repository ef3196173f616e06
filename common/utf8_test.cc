#include "common/utf8.h"

#include <string>

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(DecodeUtf8Test, DecodesEachLength) {
  struct Case {
    std::string bytes;
    uint32_t code_point;
  };
  const Case cases[] = {
      {"A", 0x41},
      {std::string(1, '\0'), 0x0},
      {"\xC3\xA9", 0xE9},              // é
      {"\xE2\x89\xA0", 0x2260},        // ≠
      {"\xE3\x80\x80", 0x3000},        // ideographic space
      {"\xF0\x9F\xA4\x96", 0x1F916},   // 🤖
      {"\xF4\x8F\xBF\xBF", 0x10FFFF},  // the last scalar value
  };
  for (const Case& c : cases) {
    uint32_t cp = 0xFFFFFFFF;
    EXPECT_EQ(DecodeUtf8(c.bytes, 0, &cp), c.bytes.size()) << c.code_point;
    EXPECT_EQ(cp, c.code_point);
  }
}

TEST(DecodeUtf8Test, DecodesAtAnOffset) {
  const std::string text = "a\xC3\xA9z";
  uint32_t cp = 0;
  EXPECT_EQ(DecodeUtf8(text, 1, &cp), 2u);
  EXPECT_EQ(cp, 0xE9u);
  EXPECT_EQ(DecodeUtf8(text, 3, &cp), 1u);
  EXPECT_EQ(cp, static_cast<uint32_t>('z'));
}

TEST(DecodeUtf8Test, RefusesWhatIsNotAShortestFormScalarValue) {
  const std::string bad[] = {
      "\x80",              // a continuation byte first
      "\xFF",              // never a lead byte
      "\xF8\x88\x80\x80",  // a five-byte lead
      "\xC3",              // truncated
      "\xE2\x89",          // truncated
      "\xC3\x28",          // a non-continuation second byte
      "\xC0\xAF",          // overlong '/'
      "\xE0\x80\xAF",      // overlong '/'
      "\xED\xA0\x80",      // a surrogate, U+D800
      "\xF4\x90\x80\x80",  // U+110000
  };
  for (const std::string& bytes : bad) {
    uint32_t cp = 7;
    EXPECT_EQ(DecodeUtf8(bytes, 0, &cp), 0u) << testing::PrintToString(bytes);
    EXPECT_EQ(cp, 7u) << "left alone on failure";
  }
}

TEST(IsValidUtf8Test, WholeStrings) {
  EXPECT_TRUE(IsValidUtf8(""));
  EXPECT_TRUE(IsValidUtf8("pick up the red block"));
  EXPECT_TRUE(
      IsValidUtf8("\xC3\xBCn\xC3\xAF"
                  "code \xE2\x89\xA0 ascii"));
  EXPECT_FALSE(IsValidUtf8("x\xC3\x28"));
  EXPECT_FALSE(IsValidUtf8("ends badly \xE2\x89"));
  EXPECT_FALSE(IsValidUtf8("\xED\xBF\xBF"));
}

TEST(FirstInvalidUtf8Test, PointsAtTheLeadByteOfTheBrokenSequence) {
  EXPECT_EQ(FirstInvalidUtf8(""), std::nullopt);
  EXPECT_EQ(FirstInvalidUtf8("\xC3\xBCn ok"), std::nullopt);
  EXPECT_EQ(FirstInvalidUtf8("x\xC3\x28"), 1u);             // a lead byte without its continuation
  EXPECT_EQ(FirstInvalidUtf8("ab\xE0\x80\x80"), 2u);        // overlong
  EXPECT_EQ(FirstInvalidUtf8("\xC3\xBC\xED\xA0\x80"), 2u);  // a surrogate after a valid pair
  EXPECT_EQ(FirstInvalidUtf8("ends badly \xE2\x89"), 11u);
}

}  // namespace
}  // namespace seam
