// libseam_sentencepiece_plugin.so: the only object linking libsentencepiece; see
// sentencepiece_plugin_abi.h for why, and for the contract.
#include <sentencepiece_processor.h>

#include <algorithm>
#include <cstring>
#include <exception>
#include <string>
#include <string_view>
#include <vector>

#include "server/preprocess/sentencepiece_plugin_abi.h"

namespace {

void WriteError(const std::string& message, char* error, size_t error_len) {
  if (error == nullptr || error_len == 0) return;
  const size_t n = std::min(message.size(), error_len - 1);
  std::memcpy(error, message.data(), n);
  error[n] = '\0';
}

}  // namespace

extern "C" {

__attribute__((visibility("default"))) int seam_spm_abi_version(void) { return SEAM_SPM_ABI_VERSION; }

__attribute__((visibility("default"))) void* seam_spm_load(const char* path, char* error, size_t error_len) {
  try {
    auto* processor = new sentencepiece::SentencePieceProcessor();
    const sentencepiece::util::Status status = processor->Load(path);
    if (!status.ok()) {
      WriteError(status.ToString(), error, error_len);
      delete processor;
      return nullptr;
    }
    return processor;
  } catch (const std::exception& e) {  // nothing may unwind across the C ABI
    WriteError(e.what(), error, error_len);
    return nullptr;
  }
}

__attribute__((visibility("default"))) int seam_spm_bos_id(const void* handle) {
  return static_cast<const sentencepiece::SentencePieceProcessor*>(handle)->bos_id();
}

__attribute__((visibility("default"))) int seam_spm_piece_size(const void* handle) {
  return static_cast<const sentencepiece::SentencePieceProcessor*>(handle)->GetPieceSize();
}

__attribute__((visibility("default"))) long seam_spm_encode(const void* handle, const char* text, size_t text_len,
                                                            int* ids, size_t capacity, char* error, size_t error_len) {
  try {
    std::vector<int> pieces;
    const auto* processor = static_cast<const sentencepiece::SentencePieceProcessor*>(handle);
    const sentencepiece::util::Status status = processor->Encode(std::string_view(text, text_len), &pieces);
    if (!status.ok()) {
      WriteError(status.ToString(), error, error_len);
      return -1;
    }
    std::copy_n(pieces.begin(), std::min(pieces.size(), capacity), ids);
    return static_cast<long>(pieces.size());
  } catch (const std::exception& e) {
    WriteError(e.what(), error, error_len);
    return -1;
  }
}

__attribute__((visibility("default"))) void seam_spm_free(void* handle) {
  delete static_cast<sentencepiece::SentencePieceProcessor*>(handle);
}

}  // extern "C"
