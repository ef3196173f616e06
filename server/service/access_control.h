// Access control for seam-server: transport security (TLS, mutual TLS) and an optional
// bearer token, plus the listen-address checks that decide what the startup log warns.
//
// Contract
// - MakeServerCredentials: insecure credentials when no certificate is configured; TLS
//   with the PEM certificate chain and key otherwise; mutual TLS (client certificates
//   required and verified against the CA bundle) when a client CA file is given too. A key
//   without a certificate (or the reverse), a client CA without a server certificate, and
//   unreadable or empty files are INVALID_ARGUMENT naming the seam-server flag.
// - LoadAuthToken: the bearer token from a file (surrounding whitespace removed, so a
//   trailing newline is fine) or, when no file is named, from the environment variable
//   SEAM_AUTH_TOKEN; none configured = "" (authentication off). Never from a flag, so the
//   token does not show in `ps`. An empty file or a token with inner whitespace is
//   INVALID_ARGUMENT naming the source.
// - CheckBearerToken: OK when `token` is empty (off) or the call's metadata carries
//   "authorization: Bearer <token>"; otherwise UNAUTHENTICATED saying which is wrong
//   (missing or wrong), never echoing what the client sent. The comparison takes the same
//   time wherever the strings differ.
// - IsLoopbackListen: "127.x.x.x:P", "localhost:P" and "[::1]:P" are loopback; anything
//   else (0.0.0.0, a public IP, a host name) is not.
// Thread-safety: stateless functions.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include <grpcpp/security/server_credentials.h>
#include <grpcpp/server_context.h>

#include "common/status.h"

namespace seam {

inline constexpr char kAuthTokenEnv[] = "SEAM_AUTH_TOKEN";

struct TlsFiles {
  std::string cert_file;       // --tls-cert: PEM certificate chain
  std::string key_file;        // --tls-key: PEM private key
  std::string client_ca_file;  // --tls-client-ca: PEM CA bundle; set = mutual TLS
  bool enabled() const { return !cert_file.empty() || !key_file.empty(); }
};

Result<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsFiles& tls);

Result<std::string> LoadAuthToken(const std::string& token_file);

// `authorization`: the call's "authorization" metadata value, if it sent one.
Status CheckBearerToken(std::optional<std::string_view> authorization, const std::string& token);
// CheckBearerToken on a gRPC call's "authorization" metadata (every seam.v1 service).
Status CheckCallToken(const grpc::ServerContextBase& context, const std::string& token);

// The same check for openpi's clients, whose header is "Authorization: Api-Key <key>": OK
// when `token` is empty or the key matches; UNAUTHENTICATED saying which is wrong otherwise.
Status CheckApiKey(std::optional<std::string_view> authorization, const std::string& token);

bool IsLoopbackListen(const std::string& listen);

}  // namespace seam
