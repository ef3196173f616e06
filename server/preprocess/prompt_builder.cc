#include "server/preprocess/prompt_builder.h"

#include <algorithm>
#include <array>

#include "common/utf8.h"

namespace seam {
namespace {

// Python's str.isspace() code points: general category Zs or bidi class WS, B or S. These
// are what `str.strip()` removes, so a prompt padded with e.g. U+00A0 cleans the same way.
bool IsPythonWhitespace(uint32_t cp) {
  if (cp <= 0x20) return cp == 0x20 || (cp >= 0x09 && cp <= 0x0D) || (cp >= 0x1C && cp <= 0x1F);
  switch (cp) {
    case 0x85:
    case 0xA0:
    case 0x1680:
    case 0x2028:
    case 0x2029:
    case 0x202F:
    case 0x205F:
    case 0x3000: return true;
    default: return cp >= 0x2000 && cp <= 0x200A;
  }
}

// numpy.linspace(-1, 1, 257)[:-1]: every entry is −1 + i/128, exact in binary.
const std::array<double, 256>& StateBins() {
  static const std::array<double, 256> bins = [] {
    std::array<double, 256> b{};
    for (size_t i = 0; i < b.size(); ++i) b[i] = -1.0 + static_cast<double>(i) / 128.0;
    return b;
  }();
  return bins;
}

// The text around the state, shared by both ways of writing the bins.
constexpr std::string_view kStatePromptTail = ";\nAction: ";

std::string StatePromptHead(std::string_view cleaned) {
  std::string head = "Task: ";
  head += cleaned;
  head += ", State: ";
  return head;
}

}  // namespace

Result<StateInput> ParseStateInput(std::string_view name) {
  if (name == "discrete_in_prompt") return StateInput::kDiscreteInPrompt;
  if (name == "state_tokens") return StateInput::kStateTokens;
  if (name == "none") return StateInput::kNone;
  return InvalidArgumentError("state_input must be \"discrete_in_prompt\", \"state_tokens\" or \"none\", got \"" +
                              std::string(name) + "\"");
}

Result<std::string> CleanPrompt(std::string_view prompt) {
  size_t begin = prompt.size();  // start of the first non-whitespace code point
  size_t end = 0;                // end of the last one
  for (size_t i = 0; i < prompt.size();) {
    uint32_t cp = 0;
    const size_t len = DecodeUtf8(prompt, i, &cp);
    if (len == 0) {
      return InvalidArgumentError(std::string(PromptBuilder::kPromptField) +
                                  " must be valid UTF-8 (bad byte at offset " + std::to_string(i) + ")");
    }
    if (!IsPythonWhitespace(cp)) {
      begin = std::min(begin, i);
      end = i + len;
    }
    i += len;
  }
  if (begin >= end) return std::string();
  std::string cleaned(prompt.substr(begin, end - begin));
  // Byte-wise is safe: ASCII bytes never occur inside a multi-byte UTF-8 sequence.
  for (char& c : cleaned) {
    if (c == '_' || c == '\n') c = ' ';
  }
  return cleaned;
}

int PromptStateBin(float s) {
  const auto& bins = StateBins();
  // numpy.digitize(x, bins) with increasing bins and right=False is the count of bins <= x,
  // in [0, 256]; minus one, as openpi writes it: [−1, 255].
  const auto index = std::upper_bound(bins.begin(), bins.end(), static_cast<double>(s)) - bins.begin();
  return static_cast<int>(index) - 1;
}

int DiscretizeStateValue(float s) { return std::max(PromptStateBin(s), 0); }

std::string DiscreteStatePromptText(std::string_view cleaned, const float* normalized_state, size_t state_size) {
  std::string text = StatePromptHead(cleaned);
  text.reserve(text.size() + 4 * state_size + kStatePromptTail.size());
  for (size_t i = 0; i < state_size; ++i) {
    if (i > 0) text += ' ';
    text += std::to_string(PromptStateBin(normalized_state[i]));
  }
  text += kStatePromptTail;
  return text;
}

Result<PromptBuilder> PromptBuilder::Create(std::shared_ptr<const Tokenizer> tokenizer, StateInput state_input,
                                            int max_tokens) {
  if (tokenizer == nullptr) return InvalidArgumentError("PromptBuilder needs a tokenizer");
  if (max_tokens < 1) {
    return InvalidArgumentError("max_tokens must be >= 1, got " + std::to_string(max_tokens));
  }
  if (state_input == StateInput::kStateTokens && dynamic_cast<const ByteTokenizer*>(tokenizer.get()) == nullptr) {
    return InvalidArgumentError(
        "state_input \"state_tokens\" needs the byte tokenizer: its state ids follow the byte "
        "vocabulary");
  }
  std::vector<int64_t> state_tail_tokens;
  if (state_input == StateInput::kStateTokens) {
    auto tail = tokenizer->Encode(kStatePromptTail, /*add_bos=*/false);
    if (!tail.ok()) return tail.status().WithContext(kPromptField);
    state_tail_tokens = std::move(*tail);
  }
  return PromptBuilder(std::move(tokenizer), state_input, max_tokens, std::move(state_tail_tokens));
}

Result<std::vector<int64_t>> PromptBuilder::Tokenize(std::string_view prompt, const float* normalized_state,
                                                     size_t state_size) const {
  SEAM_ASSIGN_OR_RETURN(const std::string cleaned, CleanPrompt(prompt));
  if (state_input_ == StateInput::kDiscreteInPrompt) {
    const std::string text = DiscreteStatePromptText(cleaned, normalized_state, state_size);
    auto tokens = tokenizer_->Encode(text, /*add_bos=*/true);
    if (!tokens.ok()) return tokens.status().WithContext(kPromptField);
    return tokens;
  }
  if (state_input_ == StateInput::kStateTokens) {
    auto tokens = tokenizer_->Encode(StatePromptHead(cleaned), /*add_bos=*/true);
    if (!tokens.ok()) return tokens.status().WithContext(kPromptField);
    for (size_t i = 0; i < state_size; ++i) {
      tokens->push_back(kFirstStateTokenId + DiscretizeStateValue(normalized_state[i]));
    }
    tokens->insert(tokens->end(), state_tail_tokens_.begin(), state_tail_tokens_.end());
    return tokens;
  }
  auto tokens = tokenizer_->Encode(cleaned, /*add_bos=*/true);
  if (!tokens.ok()) return tokens.status().WithContext(kPromptField);
  // openpi encodes the "\n" separately: it is the model's "start of answer" token, which a
  // joint encoding could merge into the preceding piece.
  auto newline = tokenizer_->Encode("\n", /*add_bos=*/false);
  if (!newline.ok()) return newline.status().WithContext(kPromptField);
  tokens->insert(tokens->end(), newline->begin(), newline->end());
  return tokens;
}

Result<int> PromptBuilder::BuildInto(std::string_view prompt, const float* normalized_state, size_t state_size,
                                     int64_t* tokens, uint8_t* mask) const {
  SEAM_ASSIGN_OR_RETURN(const std::vector<int64_t> ids, Tokenize(prompt, normalized_state, state_size));
  const size_t limit = static_cast<size_t>(max_tokens_);
  if (ids.size() > limit) {
    return InvalidArgumentError(std::string(kPromptField) + " needs " + std::to_string(ids.size()) +
                                " tokens but the model takes at most " + std::to_string(max_tokens_) +
                                " (max_tokens); shorten the prompt");
  }
  std::copy(ids.begin(), ids.end(), tokens);
  std::fill(tokens + ids.size(), tokens + limit, tokenizer_->pad_id());
  std::fill(mask, mask + ids.size(), uint8_t{1});
  std::fill(mask + ids.size(), mask + limit, uint8_t{0});
  return static_cast<int>(ids.size());
}

Result<PromptTokens> PromptBuilder::Build(std::string_view prompt, const std::vector<float>& normalized_state) const {
  PromptTokens out;
  out.tokens.resize(static_cast<size_t>(max_tokens_));
  out.mask.resize(static_cast<size_t>(max_tokens_));
  SEAM_ASSIGN_OR_RETURN(out.num_tokens, BuildInto(prompt, normalized_state.data(), normalized_state.size(),
                                                  out.tokens.data(), out.mask.data()));
  return out;
}

}  // namespace seam
