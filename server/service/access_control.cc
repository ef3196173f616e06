#include "server/service/access_control.h"

#include <cstdlib>
#include <fstream>
#include <sstream>

#include <grpcpp/security/server_credentials.h>

#include "common/strings.h"

namespace seam {
namespace {

Result<std::string> ReadPem(const std::string& path, const char* flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return InvalidArgumentError(std::string(flag) + " '" + path + "': cannot be read");
  std::stringstream content;
  content << in.rdbuf();
  if (content.str().empty()) return InvalidArgumentError(std::string(flag) + " '" + path + "': the file is empty");
  if (content.str().find("-----BEGIN") == std::string::npos) {
    return InvalidArgumentError(std::string(flag) + " '" + path + "': not a PEM file (no -----BEGIN line)");
  }
  return content.str();
}

Result<std::string> ValidToken(std::string token, const std::string& source) {
  token = std::string(Trim(token));
  if (token.empty()) return InvalidArgumentError(source + ": the token is empty");
  if (token.find_first_of(" \t\r\n") != std::string::npos) {
    return InvalidArgumentError(source + ": the token contains whitespace");
  }
  return token;
}

// Equal-length strings are compared in full whatever their contents, so the time taken
// does not reveal where a guess goes wrong; the length itself is not secret.
bool SameSecret(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

}  // namespace

Result<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsFiles& tls) {
  if (!tls.enabled()) {
    if (!tls.client_ca_file.empty()) {
      return InvalidArgumentError("--tls-client-ca needs --tls-cert and --tls-key (mutual TLS is TLS first)");
    }
    return grpc::InsecureServerCredentials();
  }
  if (tls.cert_file.empty()) return InvalidArgumentError("--tls-key was given without --tls-cert");
  if (tls.key_file.empty()) return InvalidArgumentError("--tls-cert was given without --tls-key");
  SEAM_ASSIGN_OR_RETURN(std::string cert, ReadPem(tls.cert_file, "--tls-cert"));
  SEAM_ASSIGN_OR_RETURN(std::string key, ReadPem(tls.key_file, "--tls-key"));
  grpc::SslServerCredentialsOptions options;
  options.pem_key_cert_pairs.push_back({key, cert});
  if (!tls.client_ca_file.empty()) {
    SEAM_ASSIGN_OR_RETURN(options.pem_root_certs, ReadPem(tls.client_ca_file, "--tls-client-ca"));
    options.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
  }
  return grpc::SslServerCredentials(options);
}

Result<std::string> LoadAuthToken(const std::string& token_file) {
  if (!token_file.empty()) {
    std::ifstream in(token_file, std::ios::binary);
    if (!in) return InvalidArgumentError("--auth-token-file '" + token_file + "': cannot be read");
    std::stringstream content;
    content << in.rdbuf();
    return ValidToken(content.str(), "--auth-token-file '" + token_file + "'");
  }
  const char* env = std::getenv(kAuthTokenEnv);
  if (env == nullptr) return std::string();
  return ValidToken(env, std::string("$") + kAuthTokenEnv);
}

Status CheckBearerToken(std::optional<std::string_view> authorization, const std::string& token) {
  if (token.empty()) return Status::Ok();
  if (!authorization) {
    return UnauthenticatedError("this server requires a bearer token: send metadata 'authorization: Bearer <token>'");
  }
  constexpr std::string_view kScheme = "Bearer ";
  const std::string_view value = *authorization;
  if (value.substr(0, kScheme.size()) != kScheme || !SameSecret(value.substr(kScheme.size()), token)) {
    return UnauthenticatedError("the bearer token in 'authorization' is not valid for this server");
  }
  return Status::Ok();
}

Status CheckApiKey(std::optional<std::string_view> authorization, const std::string& token) {
  if (token.empty()) return Status::Ok();
  if (!authorization) {
    return UnauthenticatedError("this server requires an API key: send header 'Authorization: Api-Key <key>'");
  }
  constexpr std::string_view kScheme = "Api-Key ";
  const std::string_view value = *authorization;
  if (value.substr(0, kScheme.size()) != kScheme || !SameSecret(value.substr(kScheme.size()), token)) {
    return UnauthenticatedError("the API key in 'Authorization' is not valid for this server");
  }
  return Status::Ok();
}

bool IsLoopbackListen(const std::string& listen) {
  const size_t colon = listen.rfind(':');
  const std::string host = colon == std::string::npos ? listen : listen.substr(0, colon);
  return host == "localhost" || host == "[::1]" || host.rfind("127.", 0) == 0;
}

Status CheckCallToken(const grpc::ServerContextBase& context, const std::string& token) {
  if (token.empty()) return Status::Ok();
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  std::optional<std::string_view> authorization;
  if (it != metadata.end()) authorization = std::string_view(it->second.data(), it->second.size());
  return CheckBearerToken(authorization, token);
}

}  // namespace seam
