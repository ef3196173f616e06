#include "server/preprocess/sentencepiece_tokenizer.h"

#include <sentencepiece_processor.h>

#include <filesystem>
#include <system_error>
#include <utility>

namespace seam {

SentencePieceTokenizer::SentencePieceTokenizer(
    std::unique_ptr<sentencepiece::SentencePieceProcessor> processor, int64_t bos_id,
    int64_t vocab_size)
    : processor_(std::move(processor)), bos_id_(bos_id), vocab_size_(vocab_size) {}

SentencePieceTokenizer::~SentencePieceTokenizer() = default;

Result<std::unique_ptr<SentencePieceTokenizer>> SentencePieceTokenizer::Load(
    const std::string& path) {
  // Checked first so a missing file is NOT_FOUND, not the library's generic parse error.
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error)) {
    return NotFoundError("SentencePiece model '" + path + "' does not exist or is not a file");
  }
  auto processor = std::make_unique<sentencepiece::SentencePieceProcessor>();
  const sentencepiece::util::Status status = processor->Load(path);
  if (!status.ok()) {
    return InvalidArgumentError("SentencePiece model '" + path +
                                "' cannot be loaded: " + status.ToString());
  }
  const int bos = processor->bos_id();
  if (bos < 0) {
    return InvalidArgumentError("SentencePiece model '" + path +
                                "' has no BOS piece (bos_id = -1); π0.5 prompts start with BOS");
  }
  const int vocab = processor->GetPieceSize();
  return std::unique_ptr<SentencePieceTokenizer>(
      new SentencePieceTokenizer(std::move(processor), bos, vocab));
}

Result<std::vector<int64_t>> SentencePieceTokenizer::Encode(std::string_view text,
                                                            bool add_bos) const {
  std::vector<int> pieces;
  const sentencepiece::util::Status status = processor_->Encode(text, &pieces);
  if (!status.ok()) {
    return InvalidArgumentError("SentencePiece cannot encode the text: " + status.ToString());
  }
  std::vector<int64_t> ids;
  ids.reserve(pieces.size() + (add_bos ? 1 : 0));
  if (add_bos) ids.push_back(bos_id_);
  for (const int id : pieces) ids.push_back(id);
  return ids;
}

Result<std::shared_ptr<const Tokenizer>> LoadTokenizer(std::string_view type,
                                                       const std::string& model_path) {
  if (type == "byte") return std::shared_ptr<const Tokenizer>(std::make_shared<ByteTokenizer>());
  if (type == "sentencepiece") {
    SEAM_ASSIGN_OR_RETURN(std::unique_ptr<SentencePieceTokenizer> tokenizer,
                          SentencePieceTokenizer::Load(model_path));
    return std::shared_ptr<const Tokenizer>(std::move(tokenizer));
  }
  return InvalidArgumentError("tokenizer type must be \"byte\" or \"sentencepiece\", got \"" +
                              std::string(type) + "\"");
}

}  // namespace seam
