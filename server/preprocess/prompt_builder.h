// PromptBuilder: the task prompt (and, for π0.5, the discretized state) -> padded tokens.
//
// Contract (openpi's PaligemmaTokenizer.tokenize, π0.5 format)
// - cleaned = prompt.strip() (Python's: Unicode whitespace at both ends), then every "_" and
//   every "\n" replaced by " ". The prompt must be valid UTF-8.
// - StateInput::kDiscreteInPrompt: each normalized state value s becomes a bin
//     b = digitize(s, linspace(−1, 1, 257)[:−1]) − 1, unclipped, exactly as openpi writes it
//   where numpy's digitize returns i with bins[i−1] ≤ s < bins[i]. So b = floor((s+1)·128)
//   for s in [−1, 1); s ≥ 1 − 1/128 (1.0 and above included) gives 255; s < −1 (a state
//   below the checkpoint's q01) gives −1, written as "-1". Text:
//     "Task: {cleaned}, State: {b0} {b1} ... {bn-1};\nAction: "
//   (state_dim 0 gives "State: ;"), tokens = Encode(text, add_bos=true).
// - StateInput::kStateTokens (toy bundles, byte tokenizer only): the same text, but each
//   bin, clipped to [0, 255], is one token, id kFirstStateTokenId + b, instead of its
//   decimal digits:
//     Encode("Task: {cleaned}, State: ", add_bos=true) ++ [259 + b0, ..., 259 + bn-1]
//       ++ Encode(";\nAction: ", add_bos=false)
//   Why: a small LM trained from scratch reads three digit bytes per value only to a few
//   bins; one embedding per bin is read exactly. The model's vocabulary must hold
//   kFirstStateTokenId + 256 ids.
// - StateInput::kNone: tokens = Encode(cleaned, add_bos=true) ++ Encode("\n", add_bos=false);
//   the state is ignored.
// - Padding: tokens are padded with tokenizer.pad_id() to max_tokens; mask[i] = 1 for the
//   real tokens, 0 for padding. A prompt needing more than max_tokens is INVALID_ARGUMENT
//   naming observation.prompt and both lengths; it is never truncated (openpi truncates
//   with a warning, which silently drops the end of the state or the "Action: " cue).
// Thread-safety: immutable after Create; Build/Tokenize are safe to call concurrently if
// the tokenizer's Encode is (every Tokenizer here is).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "common/status.h"
#include "server/preprocess/tokenizer.h"

namespace seam {

enum class StateInput { kDiscreteInPrompt, kStateTokens, kNone };

// The id of state bin 0 under StateInput::kStateTokens: right after the byte vocabulary.
inline constexpr int64_t kFirstStateTokenId = ByteTokenizer::kVocabSize;
inline constexpr int kNumStateBins = 256;

// "discrete_in_prompt", "state_tokens" or "none", the manifest's spellings.
Result<StateInput> ParseStateInput(std::string_view name);

// The cleaned prompt; INVALID_ARGUMENT naming observation.prompt for invalid UTF-8.
Result<std::string> CleanPrompt(std::string_view prompt);

// One normalized state value's bin in [0, 255], as a state token reads it (see the contract).
// `s` must be finite.
int DiscretizeStateValue(float s);
// The bin openpi writes into the prompt's text, in [−1, 255]: −1 below −1, unclipped.
int PromptStateBin(float s);

// "Task: {cleaned}, State: {bins};\nAction: " for already-normalized state values.
std::string DiscreteStatePromptText(std::string_view cleaned, const float* normalized_state, size_t state_size);

struct PromptTokens {
  std::vector<int64_t> tokens;  // [max_tokens]
  std::vector<uint8_t> mask;    // [max_tokens], 1 = real token
  int num_tokens = 0;           // real tokens, the rest is padding
};

class PromptBuilder {
 public:
  static constexpr std::string_view kPromptField = "observation.prompt";

  // INVALID_ARGUMENT for a null tokenizer, max_tokens < 1, or kStateTokens with a
  // tokenizer other than ByteTokenizer (its ids would collide with the state tokens).
  static Result<PromptBuilder> Create(std::shared_ptr<const Tokenizer> tokenizer, StateInput state_input,
                                      int max_tokens);

  // The unpadded token sequence; any length.
  Result<std::vector<int64_t>> Tokenize(std::string_view prompt, const float* normalized_state,
                                        size_t state_size) const;

  // Padded into tokens[0, max_tokens) and mask[0, max_tokens); returns the real length.
  Result<int> BuildInto(std::string_view prompt, const float* normalized_state, size_t state_size, int64_t* tokens,
                        uint8_t* mask) const;

  Result<PromptTokens> Build(std::string_view prompt, const std::vector<float>& normalized_state) const;

  StateInput state_input() const { return state_input_; }
  int max_tokens() const { return max_tokens_; }

 private:
  PromptBuilder(std::shared_ptr<const Tokenizer> tokenizer, StateInput state_input, int max_tokens,
                std::vector<int64_t> state_tail_tokens)
      : tokenizer_(std::move(tokenizer)),
        state_input_(state_input),
        max_tokens_(max_tokens),
        state_tail_tokens_(std::move(state_tail_tokens)) {}

  std::shared_ptr<const Tokenizer> tokenizer_;
  StateInput state_input_;
  int max_tokens_;
  // kStateTokens: the tokens of the fixed text after the state, encoded once at Create
  // rather than on every request.
  std::vector<int64_t> state_tail_tokens_;
};

}  // namespace seam
