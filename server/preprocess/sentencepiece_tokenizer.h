// SentencePieceTokenizer: a Tokenizer backed by a SentencePiece model file (libsentencepiece),
// e.g. PaliGemma's paligemma_tokenizer.model for real π0.5 checkpoints.
//
// Contract
// - Load(path) reads and parses the model. NOT_FOUND when the file does not exist,
//   INVALID_ARGUMENT when it is not a SentencePiece model or has no BOS piece (π0.5 prompts
//   always start with BOS); the message names the path.
// - Encode(text, add_bos) equals Python's `sp.encode(text, add_bos=add_bos)` with default
//   options (no sampling, no EOS): the model's own normalization applies. BOS is the model's
//   bos_id(). pad_id() is 0, as openpi pads (PaliGemma's <pad> is also 0).
// - Library: seam_sentencepiece, apart from seam_preprocess. Debian 12's
//   libsentencepiece0 carries its own copy of protobuf 3.14 with exported symbols; a
//   process that also loads the system libprotobuf 3.21 (anything with gRPC) aborts at
//   start-up ("compiled against version 3.14.0 ... installed version 3.21.12") or crashes,
//   before any tokenizer is used. So the gRPC server must not link this library; tests and
//   gRPC-free tools may.
// Thread-safety: immutable after Load; Encode is safe to call concurrently (the processor's
// encode path is const and keeps no per-call state).
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include "server/preprocess/tokenizer.h"

namespace sentencepiece {
class SentencePieceProcessor;
}  // namespace sentencepiece

namespace seam {

class SentencePieceTokenizer final : public Tokenizer {
 public:
  static Result<std::unique_ptr<SentencePieceTokenizer>> Load(const std::string& path);
  ~SentencePieceTokenizer() override;

  Result<std::vector<int64_t>> Encode(std::string_view text, bool add_bos) const override;
  int64_t pad_id() const override { return 0; }

  int64_t bos_id() const { return bos_id_; }
  int64_t vocab_size() const { return vocab_size_; }

 private:
  SentencePieceTokenizer(std::unique_ptr<sentencepiece::SentencePieceProcessor> processor,
                         int64_t bos_id, int64_t vocab_size);

  std::unique_ptr<sentencepiece::SentencePieceProcessor> processor_;
  int64_t bos_id_;
  int64_t vocab_size_;
};

// The tokenizer a manifest names: type "byte" (model_path ignored) or "sentencepiece"
// (model_path is the model file, already joined to the bundle directory). INVALID_ARGUMENT
// for another type; SentencePieceTokenizer::Load's errors otherwise.
Result<std::shared_ptr<const Tokenizer>> LoadTokenizer(std::string_view type,
                                                       const std::string& model_path);

}  // namespace seam
