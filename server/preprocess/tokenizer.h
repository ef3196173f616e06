// Tokenizer: prompt text -> token ids for the prefix LM; ByteTokenizer for toy bundles.
//
// Contract
// - Encode(text, add_bos) returns the ids of `text` (UTF-8), preceded by the model's BOS id
//   when add_bos is set; no EOS, no padding, no truncation (PromptBuilder pads and checks the
//   length). pad_id() is the id written at padded positions (0 for π0.5, as openpi pads).
// - Errors are a Status (e.g. the SentencePiece library refusing the input), never an
//   exception.
// - Implementations: ByteTokenizer (here) and IsolatedSentencePieceTokenizer (the PaliGemma
//   model for real π0.5 checkpoints: isolated_sentencepiece_tokenizer.h), which reaches
//   libsentencepiece only through a dlopened plugin, because Debian's libsentencepiece
//   cannot be loaded into a process that also loads libprotobuf, i.e. the gRPC server.
// Thread-safety: every implementation is immutable after construction; Encode is safe to
// call concurrently.
#pragma once

#include <cstdint>
#include <string_view>
#include <vector>

#include "common/status.h"

namespace seam {

class Tokenizer {
 public:
  virtual ~Tokenizer() = default;
  virtual Result<std::vector<int64_t>> Encode(std::string_view text, bool add_bos) const = 0;
  virtual int64_t pad_id() const = 0;
};

// The toy bundles' tokenizer: one id per UTF-8 byte, id = 3 + byte, so ids lie in
// [0, kVocabSize): 0 pad, 1 BOS, 2 reserved (EOS), 3..258 the bytes. A model used with it
// needs a vocabulary of at least kVocabSize (the tiny config has 512).
class ByteTokenizer final : public Tokenizer {
 public:
  static constexpr int64_t kPadId = 0;
  static constexpr int64_t kBosId = 1;
  static constexpr int64_t kEosId = 2;
  static constexpr int64_t kFirstByteId = 3;
  static constexpr int64_t kVocabSize = kFirstByteId + 256;

  Result<std::vector<int64_t>> Encode(std::string_view text, bool add_bos) const override;
  int64_t pad_id() const override { return kPadId; }
};

}  // namespace seam
