// UTF-8 decoding, strict: the prompt cleaner walks prompts code point by code point, and
// whoever must refuse text that is not UTF-8 (prompts, metric label values) checks it here.
//
// Contract
// - DecodeUtf8(text, i, &cp) decodes the sequence starting at byte i (< text.size()) and
//   returns its length in bytes (1 to 4), with the code point in *cp; it returns 0, leaving
//   *cp alone, when the bytes there are not the shortest-form encoding of a Unicode scalar
//   value: a continuation or 0xF8..0xFF lead byte, a truncated sequence, an overlong form,
//   a surrogate (U+D800..U+DFFF) or a value past U+10FFFF.
// - FirstInvalidUtf8(text): the index of the first byte where no such sequence starts (the
//   lead byte of the broken sequence), or nullopt when the whole text is valid.
// - IsValidUtf8(text): every byte belongs to such a sequence; the empty string is valid.
// Thread-safety: pure functions.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

namespace seam {

size_t DecodeUtf8(std::string_view text, size_t i, uint32_t* cp);

std::optional<size_t> FirstInvalidUtf8(std::string_view text);

bool IsValidUtf8(std::string_view text);

}  // namespace seam
