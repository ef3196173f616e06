#include "server/preprocess/tokenizer.h"

namespace seam {

Result<std::vector<int64_t>> ByteTokenizer::Encode(std::string_view text, bool add_bos) const {
  std::vector<int64_t> ids;
  ids.reserve(text.size() + (add_bos ? 1 : 0));
  if (add_bos) ids.push_back(kBosId);
  for (const char c : text) {
    ids.push_back(kFirstByteId + static_cast<int64_t>(static_cast<unsigned char>(c)));
  }
  return ids;
}

}  // namespace seam
