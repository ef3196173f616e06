// The C ABI between seam_preprocess and libseam_sentencepiece_plugin.so.
//
// Contract
// - Why a plugin: Debian 12's libsentencepiece0 carries its own protobuf 3.14 with exported
//   symbols. Linked into a process that also loads the system libprotobuf 3.21 (anything
//   with gRPC), the two copies' symbols interpose and the process aborts at start-up. The
//   plugin is the only object that links libsentencepiece; IsolatedSentencePieceTokenizer
//   dlopens it with RTLD_LOCAL | RTLD_DEEPBIND, so the plugin and libsentencepiece resolve
//   their own protobuf symbols first and the server's copy never sees them.
// - Only C types cross this boundary (no C++ exceptions, no std:: types), so the two sides
//   may even come from different builds. kSeamSpmAbiVersion changes with any signature.
// - seam_spm_load returns an opaque handle, or null with a message in `error`.
//   seam_spm_encode writes at most `capacity` ids and returns how many the text has (call
//   again with more room if larger), or −1 with a message in `error`. Encoding uses the
//   model's default options (no sampling, no BOS/EOS: the caller adds BOS).
// Thread-safety: a handle is immutable after load; encode may be called concurrently.
#pragma once

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define SEAM_SPM_ABI_VERSION 1

int seam_spm_abi_version(void);
void* seam_spm_load(const char* path, char* error, size_t error_len);
int seam_spm_bos_id(const void* handle);
int seam_spm_piece_size(const void* handle);
long seam_spm_encode(const void* handle, const char* text, size_t text_len, int* ids, size_t capacity, char* error,
                     size_t error_len);
void seam_spm_free(void* handle);

#ifdef __cplusplus
}  // extern "C"
#endif
