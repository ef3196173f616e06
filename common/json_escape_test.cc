#include "common/json_escape.h"

#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace seam {
namespace {

TEST(JsonEscapeTest, QuotesAndEscapes) {
  EXPECT_EQ(JsonQuoted("plain"), "\"plain\"");
  EXPECT_EQ(JsonQuoted(""), "\"\"");
  EXPECT_EQ(JsonEscaped("a\"b"), "a\\\"b");
  EXPECT_EQ(JsonEscaped("back\\slash"), "back\\\\slash");
  EXPECT_EQ(JsonEscaped("line\nnext\ttab\r"), "line\\nnext\\ttab\\r");
  EXPECT_EQ(JsonEscaped(std::string("\x01\x1f", 2)), "\\u0001\\u001f");
  EXPECT_EQ(JsonEscaped(std::string(1, '\0')), "\\u0000");
}

TEST(JsonEscapeTest, KeepsUtf8AndReplacesInvalidBytes) {
  EXPECT_EQ(JsonEscaped("\xC3\xA9t\xC3\xA9"), "\xC3\xA9t\xC3\xA9");
  EXPECT_EQ(JsonEscaped("bad \xFF byte"), "bad \xEF\xBF\xBD byte");  // U+FFFD
}

TEST(JsonEscapeTest, RoundTripsThroughAParser) {
  const std::string text = "say \"hi\"\n\\ \x02 \xE2\x89\xA0";
  EXPECT_EQ(nlohmann::json::parse(JsonQuoted(text)).get<std::string>(), text);
  EXPECT_EQ(nlohmann::json::parse("{\"msg\":\"" + JsonEscaped(text) + "\"}")["msg"].get<std::string>(), text);
}

}  // namespace
}  // namespace seam
