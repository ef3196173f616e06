// JSON string escaping, through nlohmann_json, for JSON written by hand around a value: the
// client's gRPC service config, seam-server's JSON log lines.
//
// Contract
// - JsonQuoted(text) is `text` as a JSON string literal, quotes included; JsonEscaped(text)
//   is the same without the surrounding quotes, for splicing into a string that is already
//   open. '"', '\\' and the control characters U+0000..U+001F are escaped (\n, \t, \r, \b,
//   \f by name, the rest as \u00XX); other characters, non-ASCII UTF-8 included, are kept.
// - Bytes that are not valid UTF-8 are replaced by U+FFFD, so the output is always valid
//   JSON; it never throws.
// Thread-safety: pure functions.
#pragma once

#include <string>
#include <string_view>

namespace seam {

std::string JsonQuoted(std::string_view text);
std::string JsonEscaped(std::string_view text);

}  // namespace seam
