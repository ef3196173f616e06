// IsolatedSentencePieceTokenizer: the SentencePiece tokenizer the gRPC server uses, loaded
// from libseam_sentencepiece_plugin.so into a private symbol scope.
//
// Contract
// - Load(model_path) finds the plugin (PluginPath()), dlopens it with RTLD_LOCAL |
//   RTLD_DEEPBIND (see sentencepiece_plugin_abi.h: Debian's libsentencepiece and gRPC's
//   protobuf cannot share one symbol scope) and loads the model. Errors: NOT_FOUND for a
//   missing model file; FAILED_PRECONDITION for a missing or wrong-ABI plugin, or a build
//   with AddressSanitizer/ThreadSanitizer (their runtimes refuse RTLD_DEEPBIND);
//   INVALID_ARGUMENT for a file that is not a SentencePiece model or has no BOS piece. Every
//   message names the path.
// - Encode(text, add_bos) equals Python's `sp.encode(text)` with BOS prepended when asked
//   (default options: no sampling, no EOS; the model's own normalization applies), i.e.
//   libsentencepiece's own ids (isolated_sentencepiece_tokenizer_test.cc checks them against
//   the library). pad_id() is 0, as openpi pads (PaliGemma's <pad> is also 0).
// - PluginPath(): $SEAM_SENTENCEPIECE_PLUGIN if set; else the build tree's plugin (a path
//   compiled in); else libseam_sentencepiece_plugin.so beside the running executable or in
//   ../lib/ from it. The first that exists wins.
// - The plugin stays loaded for the process's lifetime (dlclose of a DEEPBIND library with
//   live C++ statics is unsafe), one dlopen per process.
// Thread-safety: immutable after Load; Encode is safe to call concurrently.
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include "server/preprocess/tokenizer.h"

namespace seam {

struct SentencePiecePluginApi;

class IsolatedSentencePieceTokenizer final : public Tokenizer {
 public:
  static Result<std::unique_ptr<IsolatedSentencePieceTokenizer>> Load(const std::string& model_path);
  static std::string PluginPath();
  ~IsolatedSentencePieceTokenizer() override;

  Result<std::vector<int64_t>> Encode(std::string_view text, bool add_bos) const override;
  int64_t pad_id() const override { return 0; }
  int64_t bos_id() const { return bos_id_; }
  int64_t vocab_size() const { return vocab_size_; }

 private:
  IsolatedSentencePieceTokenizer(const SentencePiecePluginApi* api, void* handle, int64_t bos_id, int64_t vocab_size);

  const SentencePiecePluginApi* api_;  // process-lifetime, not owned
  void* handle_;                       // owned, freed through api_
  int64_t bos_id_;
  int64_t vocab_size_;
};

}  // namespace seam
