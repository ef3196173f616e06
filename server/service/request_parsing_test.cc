// FindWireProblem / UnparsableRequestError on bytes that are not requests: garbage, every
// truncation of a valid request, strings that are not UTF-8 at each depth, wire-format
// breakage; and, over many mutations of a valid request, agreement with protobuf's parser
// (a problem named exactly when protobuf refuses the bytes).
#include "server/service/request_parsing.h"

#include <cstdint>
#include <random>
#include <string>

#include <google/protobuf/stubs/logging.h>
#include <gtest/gtest.h>

#include "seam/v1/policy.pb.h"

namespace seam {
namespace {

using seam::v1::InferRequest;

// Protobuf logs every string field with invalid UTF-8 that it refuses; these tests make
// thousands on purpose.
void DiscardProtobufLog(google::protobuf::LogLevel, const char*, int, const std::string&) {}

class RequestParsingTest : public ::testing::Test {
 protected:
  void SetUp() override { previous_ = google::protobuf::SetLogHandler(&DiscardProtobufLog); }
  void TearDown() override { google::protobuf::SetLogHandler(previous_); }

 private:
  google::protobuf::LogHandler* previous_ = nullptr;
};

InferRequest ValidRequest() {
  InferRequest r;
  auto* obs = r.mutable_observation();
  obs->set_prompt("pick up the red block");
  auto* state = obs->mutable_state();
  state->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  state->add_shape(8);
  state->set_data(std::string(32, '\x01'));
  for (const char* camera : {"base_0_rgb", "left_wrist_0_rgb"}) {
    auto* image = obs->add_images();
    image->set_camera(camera);
    auto* pixels = image->mutable_pixels();
    pixels->set_dtype(seam::v1::DATA_TYPE_UINT8);
    for (int d : {4, 6, 3}) pixels->add_shape(d);
    pixels->set_data(std::string(72, '\x07'));
  }
  auto* tail = r.mutable_previous_tail();
  tail->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  tail->add_shape(2);
  tail->add_shape(7);
  tail->set_data(std::string(56, '\0'));
  r.mutable_guidance()->set_method(seam::v1::GUIDANCE_METHOD_SEAM);
  r.mutable_guidance()->set_lambda(0.2);
  r.mutable_guidance()->set_dims("position");
  r.set_seed(7);
  r.set_num_steps(10);
  r.set_request_id("req-1");
  return r;
}

bool ProtobufParses(const std::string& bytes) {
  InferRequest parsed;
  return parsed.ParseFromString(bytes);
}

// `valid` with the first occurrence of `text` (a string field's value) given bad UTF-8.
std::string WithBadUtf8(const std::string& valid, const std::string& text, char bad = '\xff') {
  std::string bytes = valid;
  const size_t at = bytes.find(text);
  EXPECT_NE(at, std::string::npos) << text;
  bytes[at + 2] = bad;
  return bytes;
}

std::string Problem(const std::string& bytes) {
  return FindWireProblem(bytes, *InferRequest::descriptor()).value_or("<none>");
}

TEST_F(RequestParsingTest, AValidRequestHasNoProblem) {
  const std::string bytes = ValidRequest().SerializeAsString();
  ASSERT_TRUE(ProtobufParses(bytes));
  EXPECT_EQ(FindWireProblem(bytes, *InferRequest::descriptor()), std::nullopt);
  EXPECT_EQ(FindWireProblem("", *InferRequest::descriptor()), std::nullopt);
  EXPECT_EQ(FindWireProblem(bytes, *seam::v1::GetMetadataRequest::descriptor()), std::nullopt)
      << "an InferRequest is a GetMetadataRequest with unknown fields";
}

TEST_F(RequestParsingTest, NamesTheStringFieldThatIsNotUtf8AtAnyDepth) {
  const std::string valid = ValidRequest().SerializeAsString();
  const std::pair<const char*, const char*> cases[] = {
      {"pick up the red block", "observation.prompt is not valid UTF-8"},
      {"left_wrist_0_rgb", "observation.images[1].camera is not valid UTF-8"},
      {"base_0_rgb", "observation.images[0].camera is not valid UTF-8"},
      {"position", "guidance.dims is not valid UTF-8"},
      {"req-1", "request_id is not valid UTF-8"},
  };
  for (const auto& [text, expected] : cases) {
    const std::string bytes = WithBadUtf8(valid, text);
    ASSERT_FALSE(ProtobufParses(bytes)) << text;
    EXPECT_NE(Problem(bytes).find(expected), std::string::npos) << Problem(bytes);
  }
  seam::v1::StartSessionRequest start;
  start.set_session_id("robot-7");
  const std::string session = WithBadUtf8(start.SerializeAsString(), "robot-7");
  const Status status = UnparsableRequestError(session, *seam::v1::StartSessionRequest::descriptor());
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(status.message().find("request could not be parsed as seam.v1.StartSessionRequest: session_id is not "
                                  "valid UTF-8"),
            0u)
      << status.message();
}

TEST_F(RequestParsingTest, Utf8RulesMatchProtobufs) {
  // Overlong forms, surrogates, code points past U+10FFFF, stray continuation bytes and
  // cut sequences are refused; every valid width is accepted. Prompts of 16 bytes each.
  const std::pair<std::string, bool> cases[] = {
      {"plain ascii text", true},
      {"caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\xa4\x96 ok", true},  // 2-, 3- and 4-byte forms
      {"\xf4\x8f\xbf\xbf max code point", true},
      {"\xc0\xaf overlong slash", false},
      {"\xe0\x80\xaf overlong 3 byte", false},
      {"\xed\xa0\x80 high surrogate", false},
      {"\xf4\x90\x80\x80 past 10ffff", false},
      {"\x80 lone continuation", false},
      {"cut at the end \xe2\x82", false},
      {"\xf5\x80\x80\x80 lead f5", false},
  };
  for (const auto& [prompt, valid] : cases) {
    InferRequest r;
    r.mutable_observation()->set_prompt("xx");  // replaced below, bytes and all
    std::string bytes = r.SerializeAsString();
    bytes.replace(bytes.find("xx"), 2, prompt);
    bytes[1] = static_cast<char>(prompt.size() + 2);  // observation's length
    bytes[3] = static_cast<char>(prompt.size());      // prompt's length
    EXPECT_EQ(ProtobufParses(bytes), valid) << prompt;
    EXPECT_EQ(FindWireProblem(bytes, *InferRequest::descriptor()).has_value(), !valid)
        << prompt << ": " << Problem(bytes);
  }
}

TEST_F(RequestParsingTest, EveryTruncationIsRefusedAndNamedWhereItCuts) {
  const std::string valid = ValidRequest().SerializeAsString();
  for (size_t size = 0; size < valid.size(); ++size) {
    const std::string cut = valid.substr(0, size);
    if (ProtobufParses(cut)) {
      // A cut at a top-level field boundary is a shorter valid request.
      EXPECT_EQ(FindWireProblem(cut, *InferRequest::descriptor()), std::nullopt) << size;
      continue;
    }
    const std::string problem = Problem(cut);
    EXPECT_NE(problem.find("the request ends inside"), std::string::npos) << size << ": " << problem;
  }
  // Cut inside the second image's pixels: named down to the bytes field.
  const std::string bytes = ValidRequest().SerializeAsString();
  const size_t second_camera = bytes.find("left_wrist_0_rgb");
  const std::string cut = bytes.substr(0, second_camera + 40);
  EXPECT_NE(Problem(cut).find("the request ends inside observation.images[1].pixels.data"), std::string::npos)
      << Problem(cut);
}

TEST_F(RequestParsingTest, GarbageIsRefusedWithWhereItBreaks) {
  const std::pair<std::string, std::string> cases[] = {
      {std::string(12, '\xff'), "malformed field tag at byte 0"},
      {std::string("\x00\x01", 2), "invalid field number 0 at byte 0"},
      {"\x0f", "invalid wire type 7 for field 1 at byte 0"},
      {"\x2c", "unexpected end-group tag for field 5 at byte 0"},
      {"\x4b\x08\x01", "the request ends inside field 9, a group opened at byte 0 and never closed"},
      {"\x08\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\x01", "malformed varint in field 1"},
      {"\x0a\x05\x0a\x03\x80\x81\x82", "the request ends inside a field tag at byte 4 (in observation.images[0])"},
      {"\x12\x04\x12\x02\x10\x80", "malformed packed varint in previous_tail.shape at byte 5"},
      {std::string("\x0a\x86\x80\x80\x80\x80\x00", 7), "malformed length of observation at byte 1"},
  };
  for (const auto& [bytes, expected] : cases) {
    EXPECT_FALSE(ProtobufParses(bytes)) << expected;
    EXPECT_NE(Problem(bytes).find(expected), std::string::npos) << Problem(bytes);
  }
  // A message nested past protobuf's depth limit, through unknown groups.
  std::string deep;
  for (int i = 0; i < 101; ++i) deep += "\x4b";  // field 9, start group
  for (int i = 0; i < 101; ++i) deep += "\x4c";  // field 9, end group
  EXPECT_FALSE(ProtobufParses(deep));
  EXPECT_NE(Problem(deep).find("nests deeper than 100 levels"), std::string::npos) << Problem(deep);
  std::string shallow;
  for (int i = 0; i < 100; ++i) shallow += "\x4b";
  for (int i = 0; i < 100; ++i) shallow += "\x4c";
  EXPECT_TRUE(ProtobufParses(shallow));
  EXPECT_EQ(FindWireProblem(shallow, *InferRequest::descriptor()), std::nullopt);

  const Status status = UnparsableRequestError(std::string(12, '\xff'), *InferRequest::descriptor());
  EXPECT_EQ(status.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(status.message(),
            "request could not be parsed as seam.v1.InferRequest: malformed field tag at byte 0 "
            "(a varint of more than 5 bytes)");
}

// Mutations of `valid` (byte replacements, bit flips, deletions, insertions): protobuf
// refuses exactly the ones FindWireProblem names a problem in. Returns how many it refused.
template <typename Message>
int CheckAgreementOnMutations(const std::string& valid, uint32_t seed, int trials) {
  std::mt19937 rng(seed);
  int refused = 0;
  for (int trial = 0; trial < trials; ++trial) {
    std::string bytes = valid;
    const int edits = 1 + static_cast<int>(rng() % 3);
    for (int e = 0; e < edits; ++e) {
      const size_t at = rng() % bytes.size();
      switch (rng() % 4) {
        case 0: bytes[at] = static_cast<char>(rng()); break;
        case 1: bytes[at] = static_cast<char>(bytes[at] ^ (1 << (rng() % 8))); break;
        case 2: bytes.erase(at, 1 + rng() % 4); break;
        default: bytes.insert(at, 1, static_cast<char>(rng())); break;
      }
      if (bytes.empty()) bytes = "\x01";
    }
    Message parsed;
    const bool parses = parsed.ParseFromString(bytes);
    const std::optional<std::string> problem = FindWireProblem(bytes, *Message::descriptor());
    refused += parses ? 0 : 1;
    EXPECT_EQ(problem.has_value(), !parses)
        << Message::descriptor()->name() << " trial " << trial << ": " << problem.value_or("no problem found");
    if (problem.has_value() == parses) break;
  }
  return refused;
}

TEST_F(RequestParsingTest, AgreesWithProtobufOnMutatedRequests) {
  const std::string infer = ValidRequest().SerializeAsString();
  EXPECT_GT(CheckAgreementOnMutations<InferRequest>(infer, 20240601, 50000), 5000);
  // Every field unknown (GetMetadataRequest has none), or one string field.
  EXPECT_GT(CheckAgreementOnMutations<seam::v1::GetMetadataRequest>(infer, 7, 20000), 1000);
  seam::v1::StartSessionRequest start;
  start.set_session_id("robot-7-\xc3\xa9-\xf0\x9f\xa4\x96");
  EXPECT_GT(CheckAgreementOnMutations<seam::v1::StartSessionRequest>(start.SerializeAsString(), 11, 20000), 1000);
}

}  // namespace
}  // namespace seam
