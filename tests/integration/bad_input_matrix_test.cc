// The bad-input matrix through the real gRPC service (in-process server, tiny bundle): every
// case edits a valid request into a bad one and expects the code the contract promises
// (proto/seam/v1/policy.proto: INVALID_ARGUMENT for bad fields, NOT_FOUND for an unknown
// session, FAILED_PRECONDITION for a stale chunk id, RESOURCE_EXHAUSTED for a message over
// the server's 16 MiB receive limit) with a message naming the field. After each refusal
// the same server must answer a valid request with exactly the actions it gave before.
// The Python client runs a matrix of its own (test_python_bad_input.py).
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "seam/v1/policy.grpc.pb.h"
#include "server/preprocess/test_images.h"
#include "tests/integration/service_fixture.h"

namespace seam {
namespace {

using seam::v1::InferRequest;
using seam::v1::InferResponse;
using testing::BaseRequest;
using testing::kActionDim;
using testing::kHorizon;
using testing::kRealDims;
using testing::kStateDim;
using testing::Ok;
using testing::SetTensor;

// A session that has had one chunk, for the cases that misuse sessions.
struct LiveSession {
  std::string id;
  uint64_t last_chunk_id = 0;
  seam::v1::PolicyService::Stub* stub = nullptr;
};

struct BadRequestCase {
  const char* name;
  grpc::StatusCode code;
  void (*edit)(InferRequest&);
  void (*edit_in_session)(InferRequest&, const LiveSession&);  // set instead of edit
  const char* field;                                           // the message must contain this
};
void PrintTo(const BadRequestCase& c, std::ostream* os) { *os << c.name; }

BadRequestCase Invalid(const char* name, void (*edit)(InferRequest&), const char* field) {
  return {name, grpc::StatusCode::INVALID_ARGUMENT, edit, nullptr, field};
}
BadRequestCase Refused(const char* name, grpc::StatusCode code, void (*edit)(InferRequest&), const char* field) {
  return {name, code, edit, nullptr, field};
}
BadRequestCase InSession(const char* name, grpc::StatusCode code, void (*edit)(InferRequest&, const LiveSession&),
                         const char* field) {
  return {name, code, nullptr, edit, field};
}

// Field editors, so each case below reads as what it breaks.
seam::v1::Tensor* State(InferRequest& r) { return r.mutable_observation()->mutable_state(); }
seam::v1::Tensor* Pixels(InferRequest& r) { return r.mutable_observation()->mutable_images(0)->mutable_pixels(); }
void SetFloat(seam::v1::Tensor* t, size_t index, float value) {
  std::memcpy(t->mutable_data()->data() + 4 * index, &value, 4);
}
void SetTensorOf(seam::v1::Tensor* t, seam::v1::DataType dtype, const std::vector<int64_t>& shape, size_t bytes) {
  t->Clear();
  const std::string zeros(bytes, '\0');
  SetTensor(t, dtype, shape, zeros.data(), zeros.size());
}
void SetTailOf(InferRequest& r, seam::v1::DataType dtype, const std::vector<int64_t>& shape, size_t bytes) {
  SetTensorOf(r.mutable_previous_tail(), dtype, shape, bytes);
}
void SetNoiseOf(InferRequest& r, seam::v1::DataType dtype, const std::vector<int64_t>& shape, size_t bytes) {
  SetTensorOf(r.mutable_initial_noise(), dtype, shape, bytes);
}
constexpr size_t kTailRows = 10;
constexpr size_t kTailBytes = kTailRows * kRealDims * 4;
constexpr size_t kNoiseBytes = static_cast<size_t>(kHorizon) * kActionDim * 4;
void SetEncoded(InferRequest& r, const std::vector<uint8_t>& bytes) {
  r.mutable_observation()->mutable_images(0)->set_encoded(std::string(bytes.begin(), bytes.end()));
}
std::vector<uint8_t> ValidPng() {
  const std::vector<uint8_t> pattern = test_images::TestPattern(32, 24);
  return test_images::EncodePng(pattern.data(), 32, 24, 3).value();
}
std::vector<uint8_t> ValidJpeg() {
  const std::vector<uint8_t> pattern = test_images::TestPattern(32, 24);
  return test_images::EncodeJpeg(pattern.data(), 32, 24).value();
}

class BadInputMatrixTest : public testing::ServiceTest, public ::testing::WithParamInterface<BadRequestCase> {
 protected:
  LiveSession StartLiveSession() {
    LiveSession session;
    session.stub = stub_.get();
    grpc::ClientContext context;
    seam::v1::StartSessionResponse started;
    EXPECT_TRUE(Ok(stub_->StartSession(&context, seam::v1::StartSessionRequest(), &started)));
    session.id = started.session_id();
    InferRequest first = BaseRequest(3);
    first.mutable_session()->set_session_id(session.id);
    InferResponse response;
    EXPECT_TRUE(Ok(Call(first, &response)));
    session.last_chunk_id = response.chunk_id();
    return session;
  }
};

TEST_P(BadInputMatrixTest, RefusedWithTheContractCodeNamingTheFieldAndTheServerStaysUp) {
  const BadRequestCase& c = GetParam();
  InferResponse before;
  ASSERT_TRUE(Ok(Call(BaseRequest(9), &before)));

  InferRequest request = BaseRequest(9);
  if (c.edit_in_session != nullptr) {
    c.edit_in_session(request, StartLiveSession());
  } else {
    c.edit(request);
  }
  InferResponse response;
  const grpc::Status s = Call(request, &response);
  EXPECT_EQ(s.error_code(), c.code) << s.error_message();
  EXPECT_NE(s.error_message().find(c.field), std::string::npos) << s.error_message();
  EXPECT_FALSE(response.has_actions()) << "never an answer with an error";

  // The same valid request gets the same chunk: nothing the bad one did stuck.
  InferResponse after;
  ASSERT_TRUE(Ok(Call(BaseRequest(9), &after)));
  EXPECT_EQ(after.actions().shape_size(), 2);
  EXPECT_EQ(after.actions().data(), before.actions().data());
}

INSTANTIATE_TEST_SUITE_P(
    Matrix, BadInputMatrixTest,
    ::testing::Values(
        // --- the observation
        Invalid(
            "NoObservation", [](InferRequest& r) { r.clear_observation(); }, "observation"),
        Invalid(
            "PromptOverTokenBudget",
            [](InferRequest& r) { r.mutable_observation()->set_prompt(std::string(200, 'a')); }, "observation.prompt"),
        Invalid(
            "PromptOverByteLimit", [](InferRequest& r) { r.mutable_observation()->set_prompt(std::string(9000, 'a')); },
            "observation.prompt"),
        // --- state: dtype, shape, bytes, values
        Invalid(
            "StateMissing", [](InferRequest& r) { r.mutable_observation()->clear_state(); }, "observation.state"),
        Invalid(
            "StateWrongDtype",
            [](InferRequest& r) { SetTensorOf(State(r), seam::v1::DATA_TYPE_INT64, {kStateDim}, kStateDim * 8); },
            "observation.state"),
        Invalid(
            "StateNoDtype", [](InferRequest& r) { State(r)->set_dtype(seam::v1::DATA_TYPE_UNSPECIFIED); },
            "observation.state"),
        Invalid(
            "StateMissingShape", [](InferRequest& r) { State(r)->clear_shape(); }, "observation.state"),
        Invalid(
            "StateWrongLength", [](InferRequest& r) { State(r)->set_shape(0, 7); }, "observation.state"),
        Invalid(
            "StateBytesDoNotMatchShape", [](InferRequest& r) { State(r)->mutable_data()->pop_back(); },
            "observation.state"),
        Invalid(
            "NanState", [](InferRequest& r) { SetFloat(State(r), 0, std::nanf("")); }, "observation.state"),
        Invalid(
            "InfState", [](InferRequest& r) { SetFloat(State(r), 3, -std::numeric_limits<float>::infinity()); },
            "observation.state"),
        Invalid(
            "StateOutsideFloat32",
            [](InferRequest& r) {
              const std::vector<double> huge(kStateDim, 1e300);
              State(r)->Clear();
              SetTensor(State(r), seam::v1::DATA_TYPE_FLOAT64, {kStateDim}, huge.data(), huge.size() * 8);
            },
            "observation.state[0]"),
        // --- images: camera, dtype, shape, size, bytes, encoding
        Invalid(
            "UnknownCamera", [](InferRequest& r) { r.mutable_observation()->mutable_images(0)->set_camera("top"); },
            "observation.images[0].camera"),
        Invalid(
            "DuplicateCamera",
            [](InferRequest& r) { r.mutable_observation()->add_images()->CopyFrom(r.observation().images(0)); },
            "observation.images[1].camera"),
        Invalid(
            "ImageWithoutContent", [](InferRequest& r) { r.mutable_observation()->mutable_images(0)->clear_pixels(); },
            "observation.images[0]"),
        Invalid(
            "TwoChannels",
            [](InferRequest& r) {
              Pixels(r)->set_shape(2, 2);
              Pixels(r)->mutable_data()->resize(40 * 60 * 2);
            },
            "observation.images[0].pixels"),
        Invalid(
            "FourChannels",
            [](InferRequest& r) {
              SetTensorOf(Pixels(r), seam::v1::DATA_TYPE_UINT8, {40, 60, 4}, 40 * 60 * 4);
            },
            "observation.images[0].pixels"),
        Invalid(
            "PixelsWrongDtype",
            [](InferRequest& r) {
              SetTensorOf(Pixels(r), seam::v1::DATA_TYPE_FLOAT32, {40, 60, 3}, 40 * 60 * 3 * 4);
            },
            "observation.images[0].pixels"),
        Invalid(
            "PixelsRankTwo",
            [](InferRequest& r) {
              SetTensorOf(Pixels(r), seam::v1::DATA_TYPE_UINT8, {40, 180}, 40 * 180);
            },
            "observation.images[0].pixels"),
        Invalid(
            "BytesDoNotMatchShape", [](InferRequest& r) { Pixels(r)->mutable_data()->pop_back(); },
            "observation.images[0].pixels"),
        Invalid(
            "EmptyImage",
            [](InferRequest& r) {
              SetTensorOf(Pixels(r), seam::v1::DATA_TYPE_UINT8, {0, 60, 3}, 0);
            },
            "observation.images[0].pixels"),
        // Declared 100000 x 100000 (30 GB): refused from the shape, before anything is allocated.
        Invalid(
            "HugeImageDeclared",
            [](InferRequest& r) {
              SetTensorOf(Pixels(r), seam::v1::DATA_TYPE_UINT8, {100000, 100000, 3}, 3);
            },
            "observation.images[0].pixels"),
        Invalid(
            "ImageOverSideLimit",
            [](InferRequest& r) {
              SetTensorOf(Pixels(r), seam::v1::DATA_TYPE_UINT8, {4097, 2, 3}, 4097 * 2 * 3);
            },
            "observation.images[0].pixels"),
        Invalid(
            "EmptyEncoded", [](InferRequest& r) { r.mutable_observation()->mutable_images(0)->set_encoded(""); },
            "observation.images[0].encoded"),
        Invalid(
            "UndecodableJpeg",
            [](InferRequest& r) { r.mutable_observation()->mutable_images(0)->set_encoded("\xff\xd8\xff garbage"); },
            "observation.images[0]"),
        Invalid(
            "TruncatedJpeg",
            [](InferRequest& r) {
              std::vector<uint8_t> jpeg = ValidJpeg();
              jpeg.resize(jpeg.size() / 2);
              SetEncoded(r, jpeg);
            },
            "observation.images[0].encoded"),
        Invalid(
            "TruncatedPng",
            [](InferRequest& r) {
              std::vector<uint8_t> png = ValidPng();
              png.resize(png.size() / 2);
              SetEncoded(r, png);
            },
            "observation.images[0].encoded"),
        Invalid(
            "PngHeaderOnly",
            [](InferRequest& r) {
              std::vector<uint8_t> png = ValidPng();
              png.resize(8);  // the signature alone
              SetEncoded(r, png);
            },
            "observation.images[0].encoded"),
        // A few bytes declaring a 100000 x 100000 PNG: refused from the header, not decoded.
        Invalid(
            "PngDeclaringHugeImage",
            [](InferRequest& r) {
              SetEncoded(r, test_images::HandmadePng(100000, 100000, 8, 2, std::vector<uint8_t>(16, 0)));
            },
            "observation.images[0].encoded"),
        Invalid(
            "NeitherJpegNorPng",
            [](InferRequest& r) { r.mutable_observation()->mutable_images(0)->set_encoded("GIF89a\x01\x00\x01\x00"); },
            "observation.images[0].encoded"),
        // --- previous_tail: dtype, shape, bytes, values, length
        Invalid(
            "TailWrongDims",
            [](InferRequest& r) {
              SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {10, 6}, 10 * 6 * 4);
            },
            "previous_tail"),
        Invalid(
            "TailLongerThanHorizon",
            [](InferRequest& r) {
              SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {51, 7}, 51 * 7 * 4);
            },
            "previous_tail"),
        Invalid(
            "TailWrongDtype",
            [](InferRequest& r) {
              SetTailOf(r, seam::v1::DATA_TYPE_FLOAT64, {kTailRows, kRealDims}, kTailBytes * 2);
            },
            "previous_tail"),
        Invalid(
            "TailMissingShape",
            [](InferRequest& r) {
              SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {kTailRows, kRealDims}, kTailBytes);
              r.mutable_previous_tail()->clear_shape();
            },
            "previous_tail"),
        Invalid(
            "TailRankOne",
            [](InferRequest& r) { SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {kTailRows * kRealDims}, kTailBytes); },
            "previous_tail"),
        Invalid(
            "TailNoRows",
            [](InferRequest& r) {
              SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {0, kRealDims}, 0);
            },
            "previous_tail"),
        Invalid(
            "TailBytesDoNotMatchShape",
            [](InferRequest& r) {
              SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {kTailRows, kRealDims}, kTailBytes + 4);
            },
            "previous_tail"),
        Invalid(
            "InfTail",
            [](InferRequest& r) {
              SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {kTailRows, kRealDims}, kTailBytes);
              SetFloat(r.mutable_previous_tail(), 12, std::numeric_limits<float>::infinity());
            },
            "previous_tail"),
        Invalid(
            "NanTail",
            [](InferRequest& r) {
              SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {kTailRows, kRealDims}, kTailBytes);
              SetFloat(r.mutable_previous_tail(), 0, std::nanf(""));
            },
            "previous_tail"),
        // --- initial_noise
        Invalid(
            "NoiseWrongShape",
            [](InferRequest& r) {
              SetNoiseOf(r, seam::v1::DATA_TYPE_FLOAT32, {2, 5}, 40);
            },
            "initial_noise"),
        Invalid(
            "NoiseWrongDtype",
            [](InferRequest& r) {
              SetNoiseOf(r, seam::v1::DATA_TYPE_FLOAT64, {kHorizon, kActionDim}, kNoiseBytes * 2);
            },
            "initial_noise"),
        Invalid(
            "NoiseBytesDoNotMatchShape",
            [](InferRequest& r) {
              SetNoiseOf(r, seam::v1::DATA_TYPE_FLOAT32, {kHorizon, kActionDim}, kNoiseBytes - 4);
            },
            "initial_noise"),
        Invalid(
            "NanNoise",
            [](InferRequest& r) {
              SetNoiseOf(r, seam::v1::DATA_TYPE_FLOAT32, {kHorizon, kActionDim}, kNoiseBytes);
              SetFloat(r.mutable_initial_noise(), 100, std::nanf(""));
            },
            "initial_noise"),
        Invalid(
            "InfNoise",
            [](InferRequest& r) {
              SetNoiseOf(r, seam::v1::DATA_TYPE_FLOAT32, {kHorizon, kActionDim}, kNoiseBytes);
              SetFloat(r.mutable_initial_noise(), 7, -std::numeric_limits<float>::infinity());
            },
            "initial_noise"),
        // --- guidance: method, λ, M, dims, β, n, schedule
        Invalid(
            "UnknownMethod",
            [](InferRequest& r) { r.mutable_guidance()->set_method(static_cast<seam::v1::GuidanceMethod>(42)); },
            "guidance.method"),
        Invalid(
            "NegativeMethod",
            [](InferRequest& r) { r.mutable_guidance()->set_method(static_cast<seam::v1::GuidanceMethod>(-1)); },
            "guidance.method"),
        Invalid(
            "LambdaOutOfRange", [](InferRequest& r) { r.mutable_guidance()->set_lambda(2.0); }, "guidance.lambda"),
        Invalid(
            "NegativeLambda", [](InferRequest& r) { r.mutable_guidance()->set_lambda(-0.01); }, "guidance.lambda"),
        Invalid(
            "NanLambda", [](InferRequest& r) { r.mutable_guidance()->set_lambda(std::nan("")); }, "guidance.lambda"),
        Invalid(
            "WindowOutOfRange", [](InferRequest& r) { r.mutable_guidance()->set_window(0); }, "guidance.window"),
        Invalid(
            "WindowPastHorizon", [](InferRequest& r) { r.mutable_guidance()->set_window(kHorizon + 1); },
            "guidance.window"),
        Invalid(
            "UnknownDims", [](InferRequest& r) { r.mutable_guidance()->set_dims("elbow"); }, "guidance.dims"),
        Invalid(
            "DimIndexOutOfRange", [](InferRequest& r) { r.mutable_guidance()->set_dims("0,7"); }, "guidance.dims"),
        Invalid(
            "DimsEmptyList", [](InferRequest& r) { r.mutable_guidance()->set_dims(","); }, "guidance.dims"),
        Invalid(
            "DimListedTwice", [](InferRequest& r) { r.mutable_guidance()->set_dims("0,2,0"); }, "guidance.dims"),
        Invalid(
            "ZeroBeta", [](InferRequest& r) { r.mutable_guidance()->set_beta(0.0); }, "guidance.beta"),
        Invalid(
            "InfBeta", [](InferRequest& r) { r.mutable_guidance()->set_beta(std::numeric_limits<double>::infinity()); },
            "guidance.beta"),
        Invalid(
            "TooManyCandidates", [](InferRequest& r) { r.mutable_guidance()->set_num_candidates(65); },
            "guidance.num_candidates"),
        Invalid(
            "ZeroCandidates", [](InferRequest& r) { r.mutable_guidance()->set_num_candidates(0); },
            "guidance.num_candidates"),
        Invalid(
            "UnknownSchedule",
            [](InferRequest& r) {
              r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_RTC);
              r.mutable_guidance()->set_schedule("cosine");
            },
            "guidance.schedule"),
        Invalid(
            "SeamWithRtcSchedule", [](InferRequest& r) { r.mutable_guidance()->set_schedule("exp"); },
            "guidance.schedule"),
        // --- N and d
        Invalid(
            "TooManySteps", [](InferRequest& r) { r.set_num_steps(100000); }, "num_steps"),
        Invalid(
            "ZeroSteps", [](InferRequest& r) { r.set_num_steps(0); }, "num_steps"),
        Invalid(
            "NegativeInferenceDelay", [](InferRequest& r) { r.set_inference_delay(-1); }, "inference_delay"),
        Invalid(
            "InferenceDelayPastHorizon", [](InferRequest& r) { r.set_inference_delay(kHorizon + 1); },
            "inference_delay"),
        Invalid(
            "InferenceDelayPastTail",
            [](InferRequest& r) {
              SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {5, kRealDims}, 5 * kRealDims * 4);
              r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_RTC);
              r.set_inference_delay(6);
            },
            "inference_delay"),
        // --- sessions
        Invalid(
            "NegativeExecuted",
            [](InferRequest& r) {
              r.mutable_session()->set_session_id("x");
              r.mutable_session()->set_executed_actions(-1);
            },
            "session.executed_actions"),
        Invalid(
            "ExecutedPastHorizon",
            [](InferRequest& r) {
              r.mutable_session()->set_session_id("x");
              r.mutable_session()->set_executed_actions(kHorizon + 1);
            },
            "session.executed_actions"),
        Invalid(
            "EmptySessionId", [](InferRequest& r) { r.mutable_session()->set_executed_actions(3); },
            "session.session_id"),
        Refused(
            "UnknownSession", grpc::StatusCode::NOT_FOUND,
            [](InferRequest& r) { r.mutable_session()->set_session_id("no-such-robot"); },
            "session 'no-such-robot' is unknown"),
        InSession(
            "EndedSession", grpc::StatusCode::NOT_FOUND,
            [](InferRequest& r, const LiveSession& s) {
              grpc::ClientContext context;
              seam::v1::EndSessionRequest end;
              end.set_session_id(s.id);
              seam::v1::EndSessionResponse ended;
              EXPECT_TRUE(Ok(s.stub->EndSession(&context, end, &ended)));
              r.mutable_session()->set_session_id(s.id);
              r.mutable_session()->set_chunk_id(s.last_chunk_id);
            },
            "is unknown"),
        InSession(
            "StaleChunkId", grpc::StatusCode::FAILED_PRECONDITION,
            [](InferRequest& r, const LiveSession& s) {
              r.mutable_session()->set_session_id(s.id);
              r.mutable_session()->set_chunk_id(s.last_chunk_id + 1000);
              r.mutable_session()->set_executed_actions(5);
            },
            "session.chunk_id"),
        InSession(
            "ChunkIdZeroAfterTheFirstChunk", grpc::StatusCode::FAILED_PRECONDITION,
            [](InferRequest& r, const LiveSession& s) {
              r.mutable_session()->set_session_id(s.id);
              r.mutable_session()->set_chunk_id(0);  // "no chunk yet", but it has one
            },
            "session.chunk_id"),
        InSession(
            "ExecutedPastHorizonInSession", grpc::StatusCode::INVALID_ARGUMENT,
            [](InferRequest& r, const LiveSession& s) {
              r.mutable_session()->set_session_id(s.id);
              r.mutable_session()->set_chunk_id(s.last_chunk_id);
              r.mutable_session()->set_executed_actions(kHorizon + 5);
            },
            "session.executed_actions"),
        // --- size: over the server's 16 MiB receive limit (ServerOptions::max_message_bytes),
        // refused by gRPC itself before the message is parsed.
        Refused(
            "OversizedMessage", grpc::StatusCode::RESOURCE_EXHAUSTED,
            [](InferRequest& r) {
              r.mutable_observation()->mutable_images(0)->set_encoded(std::string(17u << 20, 'x'));
            },
            "larger than max")),
    [](const auto& p) { return std::string(p.param.name); });

// Finite values that leave the model's range once in its normalized space. 3e38 stays 3e38
// under the tiny bundle's identity stats (q01 = -1, q99 = 1): refused as the input it came
// from, not later as a non-finite chunk ("actions[0]"), whichever method would use it.
INSTANTIATE_TEST_SUITE_P(
    OutsideTheModelsRange, BadInputMatrixTest,
    ::testing::Values(Invalid(
                          "HugeFiniteTail",
                          [](InferRequest& r) {
                            SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {kTailRows, kRealDims}, kTailBytes);
                            SetFloat(r.mutable_previous_tail(), 0, 3e38f);
                          },
                          "previous_tail[0][0] = 3e+38 normalizes to"),
                      Invalid(
                          "HugeFiniteTailInALaterRowWithRtc",
                          [](InferRequest& r) {
                            SetTailOf(r, seam::v1::DATA_TYPE_FLOAT32, {kTailRows, kRealDims}, kTailBytes);
                            SetFloat(r.mutable_previous_tail(), kRealDims + 5, -2e7f);
                            r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_RTC);
                          },
                          "previous_tail[1][5] = -2e+07"),
                      Invalid(
                          "HugeFiniteNoise",
                          [](InferRequest& r) {
                            SetNoiseOf(r, seam::v1::DATA_TYPE_FLOAT32, {kHorizon, kActionDim}, kNoiseBytes);
                            SetFloat(r.mutable_initial_noise(), 7, 3e38f);
                          },
                          "initial_noise: element 7 = 3e+38")),
    [](const auto& p) { return std::string(p.param.name); });

// A second request while one is in flight on a session is ABORTED (service_test.cc). A
// session id over 128 characters is refused by StartSession itself.
class SessionStartTest : public testing::ServiceTest {};

TEST_F(SessionStartTest, OverlongSessionIdIsRefusedAndTheServerStaysUp) {
  grpc::ClientContext context;
  seam::v1::StartSessionRequest start;
  start.set_session_id(std::string(129, 'r'));
  seam::v1::StartSessionResponse started;
  const grpc::Status s = stub_->StartSession(&context, start, &started);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  EXPECT_NE(s.error_message().find("session_id"), std::string::npos) << s.error_message();
  EXPECT_TRUE(started.session_id().empty());
  InferResponse good;
  EXPECT_TRUE(Ok(Call(BaseRequest(9), &good)));
}

}  // namespace
}  // namespace seam
