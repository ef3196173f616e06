// Requests that cannot be parsed, sent as raw bytes through a generic stub to the real
// gRPC service (in-process server, tiny bundle): garbage, a truncated valid message and a
// proto3 string that is not UTF-8, on every PolicyService method. Each is INVALID_ARGUMENT
// saying the request could not be parsed and why (gRPC's own deserializer would answer
// UNIMPLEMENTED with an empty message), the bearer token is still checked first, and the
// server goes on answering valid requests with the same chunk.
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>

#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <httplib.h>

#include "seam/v1/policy.grpc.pb.h"
#include "tests/integration/service_fixture.h"

namespace seam {
namespace {

using testing::BaseRequest;
using testing::Ok;

struct Method {
  const char* path;          // "/seam.v1.PolicyService/Infer"
  const char* request_type;  // its request message
};
const Method kMethods[] = {
    {"/seam.v1.PolicyService/GetMetadata", "seam.v1.GetMetadataRequest"},
    {"/seam.v1.PolicyService/Infer", "seam.v1.InferRequest"},
    {"/seam.v1.PolicyService/StartSession", "seam.v1.StartSessionRequest"},
    {"/seam.v1.PolicyService/EndSession", "seam.v1.EndSessionRequest"},
};

// `bytes` as the request of `method`, as they are, through a generic stub.
grpc::Status RawCall(const std::shared_ptr<grpc::Channel>& channel, const std::string& method, const std::string& bytes,
                     const std::string& token = "") {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
  grpc::Slice slice(bytes);
  grpc::ByteBuffer request(&slice, 1), response;
  grpc::GenericStub stub(channel);
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  grpc::Status status;
  stub.UnaryCall(&context, method, grpc::StubOptions(), &request, &response, [&](grpc::Status s) {
    std::lock_guard<std::mutex> lock(mu);
    status = std::move(s);
    done = true;
    cv.notify_one();
  });
  std::unique_lock<std::mutex> lock(mu);
  cv.wait(lock, [&] { return done; });
  return status;
}

// A valid InferRequest whose prompt is not UTF-8 (one byte of it replaced by 0xff). The
// typed stub would not send it without protobuf logging an error, so it is built as bytes.
std::string InferWithBadPrompt() {
  std::string bytes = BaseRequest(1).SerializeAsString();
  bytes[bytes.find("pick up the red block") + 4] = '\xff';
  return bytes;
}

std::string StringRequestWithBadUtf8() {
  seam::v1::StartSessionRequest request;  // EndSessionRequest has the same field 1
  request.set_session_id("robot-7");
  std::string bytes = request.SerializeAsString();
  bytes[bytes.find("robot-7") + 2] = '\xc3';  // a lead byte with no continuation
  return bytes;
}

class UnparsableRequestTest : public testing::ServiceTest {
 protected:
  std::shared_ptr<grpc::Channel> channel() const { return health_channel_; }

  void ExpectUnparsable(const grpc::Status& s, const Method& m, const std::string& problem) {
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << m.path << ": " << s.error_message();
    const std::string prefix = std::string("request could not be parsed as ") + m.request_type + ": ";
    EXPECT_EQ(s.error_message().rfind(prefix, 0), 0u) << m.path << ": " << s.error_message();
    EXPECT_NE(s.error_message().find(problem), std::string::npos) << m.path << ": " << s.error_message();
  }
};

TEST_F(UnparsableRequestTest, GarbageIsInvalidArgumentOnEveryMethod) {
  for (const Method& m : kMethods) {
    ExpectUnparsable(RawCall(channel(), m.path, std::string(16, '\xff')), m, "malformed field tag at byte 0");
    ExpectUnparsable(RawCall(channel(), m.path, std::string("\x0f\x01\x02", 3)), m, "invalid wire type 7");
  }
}

TEST_F(UnparsableRequestTest, ATruncatedMessageIsInvalidArgumentOnEveryMethod) {
  const std::string infer = BaseRequest(1).SerializeAsString();
  const std::string truncated = infer.substr(0, infer.size() / 2);
  for (const Method& m : kMethods) {
    ExpectUnparsable(RawCall(channel(), m.path, truncated), m, "the request ends inside ");
  }
  // An Infer request cut inside the image's pixels names the bytes field.
  ExpectUnparsable(RawCall(channel(), kMethods[1].path, truncated), kMethods[1],
                   "the request ends inside observation.images[0].pixels.data");
  seam::v1::StartSessionRequest start;
  start.set_session_id("robot-7");
  const std::string session = start.SerializeAsString();
  ExpectUnparsable(RawCall(channel(), kMethods[2].path, session.substr(0, session.size() - 2)), kMethods[2],
                   "the request ends inside session_id");
}

TEST_F(UnparsableRequestTest, AStringThatIsNotUtf8IsInvalidArgumentNamingTheField) {
  ExpectUnparsable(RawCall(channel(), kMethods[1].path, InferWithBadPrompt()), kMethods[1],
                   "observation.prompt is not valid UTF-8");
  for (const Method& m : {kMethods[2], kMethods[3]}) {
    ExpectUnparsable(RawCall(channel(), m.path, StringRequestWithBadUtf8()), m, "session_id is not valid UTF-8");
  }
  // To GetMetadataRequest, field 1 of the same bytes is its model_name string, which then
  // holds the prompt's invalid byte.
  ExpectUnparsable(RawCall(channel(), kMethods[0].path, InferWithBadPrompt()), kMethods[0],
                   "model_name is not valid UTF-8");
}

TEST_F(UnparsableRequestTest, ValidRequestsStillWorkAndTheServerStaysUp) {
  seam::v1::InferResponse before;
  ASSERT_TRUE(Ok(Call(BaseRequest(9), &before)));
  for (const Method& m : kMethods) {
    EXPECT_EQ(RawCall(channel(), m.path, std::string(8, '\xff')).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  }
  EXPECT_TRUE(Ok(RawCall(channel(), kMethods[0].path, "")));  // GetMetadataRequest{} is zero bytes
  // The raw path answers exactly what the typed one does.
  seam::v1::InferResponse after;
  ASSERT_TRUE(Ok(Call(BaseRequest(9), &after)));
  EXPECT_EQ(after.actions().data(), before.actions().data());
  grpc::ClientContext context;
  seam::v1::ModelMetadata metadata;
  ASSERT_TRUE(Ok(stub_->GetMetadata(&context, seam::v1::GetMetadataRequest(), &metadata)));
  EXPECT_EQ(metadata.horizon(), testing::kHorizon);
  EXPECT_EQ(HealthStatus(), "SERVING");
}

TEST_F(UnparsableRequestTest, InferCountsThemAsInvalidArgumentOfMethodUnknown) {
  const auto count = [this] {
    httplib::Client http("127.0.0.1", server_->metrics_port());
    auto page = http.Get("/metrics");
    if (!page || page->status != 200) return -1.0;
    std::istringstream lines(page->body);
    std::string line;
    while (std::getline(lines, line)) {
      if (line.rfind("seam_requests_total{", 0) == 0 && line.find("code=\"INVALID_ARGUMENT\"") != std::string::npos &&
          line.find("method=\"unknown\"") != std::string::npos) {
        return std::stod(line.substr(line.rfind(' ') + 1));
      }
    }
    return 0.0;
  };
  const double before = count();
  ASSERT_GE(before, 0.0);
  for (int i = 0; i < 3; ++i) RawCall(channel(), kMethods[1].path, std::string(8, '\xff'));
  EXPECT_EQ(count(), before + 3);
}

TEST(UnparsableRequestAuthTest, TheBearerTokenIsCheckedBeforeTheRequestIsParsed) {
  ServerOptions o;
  o.engine.model_dir = testing::TestDataPath("tiny");
  o.listen = "127.0.0.1:0";
  o.metrics_listen = "";
  o.service.auth_token = "robot-fleet-token";
  auto server = SeamServer::Start(o, LoadTorchPolicyEngine);
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto channel =
      grpc::CreateChannel("127.0.0.1:" + std::to_string((*server)->port()), grpc::InsecureChannelCredentials());
  for (const Method& m : kMethods) {
    const grpc::Status anonymous = RawCall(channel, m.path, std::string(8, '\xff'));
    EXPECT_EQ(anonymous.error_code(), grpc::StatusCode::UNAUTHENTICATED) << m.path << ": " << anonymous.error_message();
    const grpc::Status authorized = RawCall(channel, m.path, std::string(8, '\xff'), "robot-fleet-token");
    EXPECT_EQ(authorized.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << m.path << ": " << authorized.error_message();
  }
}

}  // namespace
}  // namespace seam
