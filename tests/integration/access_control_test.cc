// Access control end to end: TLS, mutual TLS and the bearer token on a real server over
// loopback, with certificates made by openssl at test time; plus the token file rules and
// the loopback check.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include "client/client_lib/policy_client.h"
#include "seam/v1/policy.grpc.pb.h"
#include "server/engine/engine_loader.h"
#include "server/service/access_control.h"
#include "server/service/seam_server.h"
#include "tests/integration/test_data.h"
#include "tests/testing/health_probe.h"

namespace seam {
namespace {

using testing::TestDataPath;
namespace fs = std::filesystem;

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A CA, a server certificate for 127.0.0.1 and a client certificate, all signed by the CA.
class Certificates {
 public:
  Certificates() {
    dir_ = fs::temp_directory_path() / ("seam_tls_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    const std::string d = dir_.string();
    const std::string script =
        "set -e; cd '" + d +
        "'; exec >openssl.log 2>&1; "
        "openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 1 -subj /CN=seam-test-ca; "
        "printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\\n' > san.ext; "
        "openssl req -newkey rsa:2048 -nodes -keyout server.key -out server.csr -subj /CN=localhost; "
        "openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 1 "
        "-extfile san.ext; "
        "openssl req -newkey rsa:2048 -nodes -keyout client.key -out client.csr -subj /CN=robot-7; "
        "openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out client.pem -days 1";
    ok_ = std::system(("bash -c \"" + script + "\"").c_str()) == 0;
  }
  ~Certificates() {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  bool ok() const { return ok_; }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  std::string log() const { return ReadFile(dir_ / "openssl.log"); }

 private:
  fs::path dir_;
  bool ok_ = false;
};

std::unique_ptr<SeamServer> Start(const TlsFiles& tls, const std::string& token = "") {
  ServerOptions o;
  o.engine.model_dir = TestDataPath("tiny");
  o.listen = "127.0.0.1:0";
  o.metrics_listen = "";
  o.tls = tls;
  o.service.auth_token = token;
  auto server = SeamServer::Start(o, LoadTorchPolicyEngine);
  EXPECT_TRUE(server.ok()) << server.status().ToString();
  return server.ok() ? std::move(server).value() : nullptr;
}

std::shared_ptr<grpc::ChannelCredentials> Tls(const Certificates& certs, bool with_client_cert) {
  grpc::SslCredentialsOptions o;
  o.pem_root_certs = ReadFile(certs.path("ca.pem"));
  if (with_client_cert) {
    o.pem_private_key = ReadFile(certs.path("client.key"));
    o.pem_cert_chain = ReadFile(certs.path("client.pem"));
  }
  return grpc::SslCredentials(o);
}

grpc::Status Metadata(int port, const std::shared_ptr<grpc::ChannelCredentials>& credentials,
                      const std::string& authorization = "") {
  auto stub = seam::v1::PolicyService::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port), credentials));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  if (!authorization.empty()) context.AddMetadata("authorization", authorization);
  seam::v1::ModelMetadata response;
  return stub->GetMetadata(&context, seam::v1::GetMetadataRequest{}, &response);
}

class TlsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { certs_ = new Certificates(); }
  static void TearDownTestSuite() {
    delete certs_;
    certs_ = nullptr;
  }
  void SetUp() override { ASSERT_TRUE(certs_->ok()) << "openssl failed:\n" << certs_->log(); }
  static Certificates* certs_;
};
Certificates* TlsTest::certs_ = nullptr;

TEST_F(TlsTest, TlsServerAnswersTlsClientsAndRefusesPlaintext) {
  auto server = Start(TlsFiles{certs_->path("server.pem"), certs_->path("server.key"), ""});
  ASSERT_NE(server, nullptr);
  const grpc::Status secure = Metadata(server->port(), Tls(*certs_, /*with_client_cert=*/false));
  EXPECT_TRUE(secure.ok()) << secure.error_message();
  const grpc::Status plain = Metadata(server->port(), grpc::InsecureChannelCredentials());
  EXPECT_EQ(plain.error_code(), grpc::StatusCode::UNAVAILABLE) << plain.error_message();
}

TEST_F(TlsTest, MutualTlsRequiresAClientCertificateFromTheCa) {
  auto server = Start(TlsFiles{certs_->path("server.pem"), certs_->path("server.key"), certs_->path("ca.pem")});
  ASSERT_NE(server, nullptr);
  const grpc::Status with_cert = Metadata(server->port(), Tls(*certs_, /*with_client_cert=*/true));
  EXPECT_TRUE(with_cert.ok()) << with_cert.error_message();
  const grpc::Status without = Metadata(server->port(), Tls(*certs_, /*with_client_cert=*/false));
  EXPECT_EQ(without.error_code(), grpc::StatusCode::UNAVAILABLE) << without.error_message();
}

TEST_F(TlsTest, BadTlsConfigurationIsAStartupErrorNamingTheFlag) {
  ServerOptions o;
  o.engine.model_dir = TestDataPath("tiny");
  o.listen = "127.0.0.1:0";
  o.metrics_listen = "";
  o.tls = TlsFiles{certs_->path("server.pem"), "", ""};
  auto no_key = SeamServer::Start(o, LoadTorchPolicyEngine);
  ASSERT_FALSE(no_key.ok());
  EXPECT_NE(no_key.status().message().find("--tls-key"), std::string::npos) << no_key.status().ToString();
  o.tls = TlsFiles{certs_->path("missing.pem"), certs_->path("server.key"), ""};
  auto missing = SeamServer::Start(o, LoadTorchPolicyEngine);
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("--tls-cert"), std::string::npos) << missing.status().ToString();
  o.tls = TlsFiles{certs_->path("san.ext"), certs_->path("server.key"), ""};  // not PEM
  auto not_pem = SeamServer::Start(o, LoadTorchPolicyEngine);
  ASSERT_FALSE(not_pem.ok());
  EXPECT_NE(not_pem.status().message().find("not a PEM file"), std::string::npos) << not_pem.status().ToString();
}

TEST_F(TlsTest, PolicyClientSpeaksMutualTlsWithATokenAndReportsAWrongOne) {
  auto server = Start(TlsFiles{certs_->path("server.pem"), certs_->path("server.key"), certs_->path("ca.pem")},
                      "robot-fleet-token");
  ASSERT_NE(server, nullptr);
  PolicyClientOptions o;
  o.targets = {"127.0.0.1:" + std::to_string(server->port())};
  o.tls = true;
  o.tls_root_certs = ReadFile(certs_->path("ca.pem"));
  o.tls_client_cert = ReadFile(certs_->path("client.pem"));
  o.tls_client_key = ReadFile(certs_->path("client.key"));
  o.auth_token = "robot-fleet-token";
  auto client = PolicyClient::Create(o);
  ASSERT_TRUE(client.ok()) << client.status().ToString();
  auto metadata = (*client)->GetMetadata();
  EXPECT_TRUE(metadata.ok()) << metadata.status().ToString();
  auto healthy = (*client)->CheckHealth();
  ASSERT_TRUE(healthy.ok()) << healthy.status().ToString();
  EXPECT_TRUE(*healthy) << "health probes go over TLS too, without the token";

  o.auth_token = "not-the-token";
  auto wrong = PolicyClient::Create(o);
  ASSERT_TRUE(wrong.ok());
  EXPECT_EQ((*wrong)->GetMetadata().status().code(), StatusCode::kUnauthenticated);

  o.tls_client_key.clear();
  EXPECT_EQ(PolicyClient::Create(o).status().code(), StatusCode::kInvalidArgument) << "a certificate without its key";
}

TEST(BearerTokenTest, PolicyCallsNeedTheTokenHealthDoesNot) {
  auto server = Start(TlsFiles{}, "s3cret-token");
  ASSERT_NE(server, nullptr);
  const auto plain = grpc::InsecureChannelCredentials();
  EXPECT_EQ(Metadata(server->port(), plain).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  const grpc::Status wrong = Metadata(server->port(), plain, "Bearer s3cret-tokex");
  EXPECT_EQ(wrong.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(wrong.error_message().find("tokex"), std::string::npos) << "never echo what the client sent";
  EXPECT_EQ(Metadata(server->port(), plain, "Basic s3cret-token").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(Metadata(server->port(), plain, "Bearer s3cret-token").ok());
  EXPECT_EQ(testing::HealthStatus(grpc::CreateChannel("127.0.0.1:" + std::to_string(server->port()), plain)), "SERVING")
      << "probes and load balancers need no secret";
}

// Guarding /metrics with no token to guard it with is a configuration error, found at start.
TEST(BearerTokenTest, MetricsGuardWithoutATokenIsAStartupError) {
  ServerOptions o;
  o.engine.model_dir = testing::TestDataPath("tiny");
  o.listen = "127.0.0.1:0";
  o.metrics_listen = "127.0.0.1:0";
  o.metrics_require_token = true;
  auto refused = SeamServer::Start(o, LoadTorchPolicyEngine);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("--metrics-require-token"), std::string::npos);
  o.service.auth_token = "s3cret-token";
  auto started = SeamServer::Start(o, LoadTorchPolicyEngine);
  EXPECT_TRUE(started.ok()) << started.status().ToString();
}

TEST(BearerTokenTest, TokenComesFromAFileOrTheEnvironmentAndIsChecked) {
  const fs::path file = fs::temp_directory_path() / ("seam_token_" + std::to_string(::getpid()));
  std::ofstream(file) << "  abc123\n";
  auto from_file = LoadAuthToken(file.string());
  ASSERT_TRUE(from_file.ok()) << from_file.status().ToString();
  EXPECT_EQ(*from_file, "abc123");
  std::ofstream(file, std::ios::trunc) << "\n";
  auto empty = LoadAuthToken(file.string());
  EXPECT_EQ(empty.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(empty.status().message().find("--auth-token-file"), std::string::npos);
  std::ofstream(file, std::ios::trunc) << "two words";
  EXPECT_EQ(LoadAuthToken(file.string()).status().code(), StatusCode::kInvalidArgument);
  fs::remove(file);
  EXPECT_EQ(LoadAuthToken(file.string()).status().code(), StatusCode::kInvalidArgument) << "a missing file";

  ::unsetenv(kAuthTokenEnv);
  auto none = LoadAuthToken("");
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(*none, "") << "nothing configured: authentication off";
  ::setenv(kAuthTokenEnv, "from-env", 1);
  auto from_env = LoadAuthToken("");
  ::unsetenv(kAuthTokenEnv);
  ASSERT_TRUE(from_env.ok());
  EXPECT_EQ(*from_env, "from-env");
}

TEST(ListenAddressTest, LoopbackIsToldApartFromPublicAddresses) {
  EXPECT_TRUE(IsLoopbackListen("127.0.0.1:50051"));
  EXPECT_TRUE(IsLoopbackListen("127.1.2.3:0"));
  EXPECT_TRUE(IsLoopbackListen("localhost:50051"));
  EXPECT_TRUE(IsLoopbackListen("[::1]:50051"));
  EXPECT_FALSE(IsLoopbackListen("0.0.0.0:50051"));
  EXPECT_FALSE(IsLoopbackListen("[::]:50051"));
  EXPECT_FALSE(IsLoopbackListen("10.0.0.5:50051"));
  EXPECT_FALSE(IsLoopbackListen("seam.example.com:50051"));
  const ServerOptions defaults;
  EXPECT_EQ(defaults.listen, "127.0.0.1:50051") << "the default serves this host only";
}

}  // namespace
}  // namespace seam
