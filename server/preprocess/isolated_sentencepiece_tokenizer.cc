#include "server/preprocess/isolated_sentencepiece_tokenizer.h"

#include <dlfcn.h>
#include <unistd.h>

#include <array>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <system_error>
#include <vector>

#include "server/preprocess/sentencepiece_plugin_abi.h"

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define SEAM_SANITIZER_BUILD 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define SEAM_SANITIZER_BUILD 1
#endif
#endif

namespace seam {

struct SentencePiecePluginApi {
  decltype(&seam_spm_abi_version) abi_version = nullptr;
  decltype(&seam_spm_load) load = nullptr;
  decltype(&seam_spm_bos_id) bos_id = nullptr;
  decltype(&seam_spm_piece_size) piece_size = nullptr;
  decltype(&seam_spm_encode) encode = nullptr;
  decltype(&seam_spm_free) free = nullptr;
};

namespace {

constexpr const char* kPluginName = "libseam_sentencepiece_plugin.so";
constexpr size_t kErrorLength = 512;

bool IsFile(const std::filesystem::path& path) {
  std::error_code error;
  return std::filesystem::is_regular_file(path, error);
}

template <typename Fn>
bool Resolve(void* library, const char* name, Fn& out) {
  out = reinterpret_cast<Fn>(dlsym(library, name));
  return out != nullptr;
}

Result<const SentencePiecePluginApi*> OpenPlugin(const std::string& path) {
#ifdef SEAM_SANITIZER_BUILD
  return FailedPreconditionError("SentencePiece plugin '" + path +
                                 "' cannot be loaded in a sanitizer build (RTLD_DEEPBIND is refused "
                                 "by the sanitizer runtime)");
#else
  if (!IsFile(path)) {
    return FailedPreconditionError("SentencePiece plugin '" + path +
                                   "' does not exist; build the seam_sentencepiece_plugin target "
                                   "or set SEAM_SENTENCEPIECE_PLUGIN");
  }
  void* library = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND);
  if (library == nullptr) {
    const char* reason = dlerror();
    return FailedPreconditionError("SentencePiece plugin '" + path +
                                   "' cannot be loaded: " + (reason != nullptr ? reason : "unknown dlopen error"));
  }
  auto api = std::make_unique<SentencePiecePluginApi>();
  const bool complete =
      Resolve(library, "seam_spm_abi_version", api->abi_version) && Resolve(library, "seam_spm_load", api->load) &&
      Resolve(library, "seam_spm_bos_id", api->bos_id) && Resolve(library, "seam_spm_piece_size", api->piece_size) &&
      Resolve(library, "seam_spm_encode", api->encode) && Resolve(library, "seam_spm_free", api->free);
  if (!complete || api->abi_version() != SEAM_SPM_ABI_VERSION) {
    return FailedPreconditionError("SentencePiece plugin '" + path + "' does not export ABI version " +
                                   std::to_string(SEAM_SPM_ABI_VERSION));
  }
  return api.release();  // process lifetime, like the library itself
#endif
}

// One plugin per process, opened on first use; a failure is remembered and repeated.
Result<const SentencePiecePluginApi*> Plugin() {
  static std::once_flag once;
  static Result<const SentencePiecePluginApi*> plugin = InternalError("unset");
  std::call_once(once, [] { plugin = OpenPlugin(IsolatedSentencePieceTokenizer::PluginPath()); });
  return plugin;
}

std::filesystem::path ExecutableDirectory() {
  std::array<char, 4096> buffer{};
  const ssize_t n = readlink("/proc/self/exe", buffer.data(), buffer.size() - 1);
  if (n <= 0) return {};
  return std::filesystem::path(std::string(buffer.data(), static_cast<size_t>(n))).parent_path();
}

}  // namespace

std::string IsolatedSentencePieceTokenizer::PluginPath() {
  if (const char* from_env = std::getenv("SEAM_SENTENCEPIECE_PLUGIN"); from_env && *from_env) {
    return from_env;
  }
  std::vector<std::filesystem::path> candidates;
#ifdef SEAM_SENTENCEPIECE_PLUGIN_BUILD_PATH
  candidates.emplace_back(SEAM_SENTENCEPIECE_PLUGIN_BUILD_PATH);
#endif
  const std::filesystem::path exe_dir = ExecutableDirectory();
  if (!exe_dir.empty()) {
    candidates.push_back(exe_dir / kPluginName);
    candidates.push_back(exe_dir / ".." / "lib" / kPluginName);
  }
  for (const auto& candidate : candidates) {
    if (IsFile(candidate)) return candidate.string();
  }
  return candidates.empty() ? std::string(kPluginName) : candidates.front().string();
}

IsolatedSentencePieceTokenizer::IsolatedSentencePieceTokenizer(const SentencePiecePluginApi* api, void* handle,
                                                               int64_t bos_id, int64_t vocab_size)
    : api_(api), handle_(handle), bos_id_(bos_id), vocab_size_(vocab_size) {}

IsolatedSentencePieceTokenizer::~IsolatedSentencePieceTokenizer() { api_->free(handle_); }

Result<std::unique_ptr<IsolatedSentencePieceTokenizer>> IsolatedSentencePieceTokenizer::Load(
    const std::string& model_path) {
  if (!IsFile(model_path)) {
    return NotFoundError("SentencePiece model '" + model_path + "' does not exist or is not a file");
  }
  SEAM_ASSIGN_OR_RETURN(const SentencePiecePluginApi* api, Plugin());
  std::array<char, kErrorLength> error{};
  void* handle = api->load(model_path.c_str(), error.data(), error.size());
  if (handle == nullptr) {
    return InvalidArgumentError("SentencePiece model '" + model_path +
                                "' cannot be loaded: " + std::string(error.data()));
  }
  const int bos = api->bos_id(handle);
  if (bos < 0) {
    api->free(handle);
    return InvalidArgumentError("SentencePiece model '" + model_path +
                                "' has no BOS piece (bos_id = -1); π0.5 prompts start with BOS");
  }
  return std::unique_ptr<IsolatedSentencePieceTokenizer>(
      new IsolatedSentencePieceTokenizer(api, handle, bos, api->piece_size(handle)));
}

Result<std::vector<int64_t>> IsolatedSentencePieceTokenizer::Encode(std::string_view text, bool add_bos) const {
  // A prompt rarely has more pieces than bytes + 1; retry once if the model says otherwise.
  std::vector<int> pieces(text.size() + 8);
  std::array<char, kErrorLength> error{};
  long n = api_->encode(handle_, text.data(), text.size(), pieces.data(), pieces.size(), error.data(), error.size());
  if (n > static_cast<long>(pieces.size())) {
    pieces.resize(static_cast<size_t>(n));
    n = api_->encode(handle_, text.data(), text.size(), pieces.data(), pieces.size(), error.data(), error.size());
  }
  if (n < 0) return InvalidArgumentError("SentencePiece cannot encode the text: " + std::string(error.data()));
  std::vector<int64_t> ids;
  ids.reserve(static_cast<size_t>(n) + (add_bos ? 1 : 0));
  if (add_bos) ids.push_back(bos_id_);
  for (long i = 0; i < n; ++i) ids.push_back(pieces[static_cast<size_t>(i)]);
  return ids;
}

}  // namespace seam
