// ValidateInferRequest's guidance fields against a hand-built manifest: defaults, ranges,
// schedules per method, and the inference delay against the tail.
#include "server/service/request_validator.h"

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace seam {
namespace {

BundleManifest Manifest() {
  BundleManifest m;
  m.horizon = 50;
  m.action_dim = 32;
  m.real_action_dim = 7;
  m.default_num_steps = 10;
  m.default_execute_steps = 10;
  m.dim_groups = {{"position", {0, 1, 2}}};
  m.cameras = {"base_0_rgb"};
  m.state_dim = 0;
  return m;
}

seam::v1::InferRequest Request(seam::v1::GuidanceMethod method, int tail_rows = 0) {
  seam::v1::InferRequest r;
  r.mutable_observation()->set_prompt("go");
  r.mutable_guidance()->set_method(method);
  if (tail_rows > 0) {
    auto* tail = r.mutable_previous_tail();
    tail->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
    tail->add_shape(tail_rows);
    tail->add_shape(7);
    tail->set_data(std::string(static_cast<size_t>(tail_rows) * 7 * 4, '\0'));
  }
  return r;
}

Result<InferenceRequest> Validate(const seam::v1::InferRequest& r, const ServiceDefaults& d = {}) {
  return ValidateInferRequest(r, Manifest(), d);
}

void ExpectInvalid(const seam::v1::InferRequest& r, const std::string& field) {
  auto v = Validate(r);
  ASSERT_FALSE(v.ok()) << "accepted; expected an error naming " << field;
  EXPECT_EQ(v.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(v.status().message().find(field), std::string::npos) << v.status().message();
}

TEST(RequestValidatorTest, EveryProtoMethodMapsToItsKind) {
  const std::pair<seam::v1::GuidanceMethod, GuidanceKind> cases[] = {
      {seam::v1::GUIDANCE_METHOD_NONE, GuidanceKind::kNone},
      {seam::v1::GUIDANCE_METHOD_SEAM, GuidanceKind::kSeam},
      {seam::v1::GUIDANCE_METHOD_SEAM_PAPER, GuidanceKind::kSeam},
      {seam::v1::GUIDANCE_METHOD_RTC, GuidanceKind::kRtc},
      {seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN, GuidanceKind::kRtcNoJacobian},
      {seam::v1::GUIDANCE_METHOD_BID, GuidanceKind::kBid}};
  for (const auto& [proto, kind] : cases) {
    auto v = Validate(Request(proto));
    ASSERT_TRUE(v.ok()) << v.status().ToString();
    EXPECT_EQ(v->guidance.method, kind) << GuidanceKindName(kind);
  }
  ServiceDefaults d;
  d.method = GuidanceKind::kBid;
  EXPECT_EQ(Validate(Request(seam::v1::GUIDANCE_METHOD_UNSPECIFIED), d)->guidance.method, GuidanceKind::kBid);
  auto unknown = Validate(Request(static_cast<seam::v1::GuidanceMethod>(42)));
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.status().message().find("NONE, SEAM, SEAM_PAPER, RTC, RTC_NO_JACOBIAN and BID"), std::string::npos);
}

TEST(RequestValidatorTest, NamesRoundTrip) {
  for (GuidanceKind kind : kAllGuidanceKinds) {
    EXPECT_EQ(GuidanceKindFromName(GuidanceKindName(kind)), kind);
  }
  EXPECT_EQ(std::string(GuidanceKindName(GuidanceKind::kRtcNoJacobian)), "rtc-nojac");
  EXPECT_FALSE(GuidanceKindFromName("act-te").has_value());
}

TEST(RequestValidatorTest, UnsetFieldsTakeTheServiceDefaults) {
  ServiceDefaults d;
  d.beta = 2.5;
  d.num_candidates = 8;
  d.schedule = PrefixSchedule::kLinear;
  auto v = Validate(Request(seam::v1::GUIDANCE_METHOD_RTC, 40), d);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(v->guidance.beta, 2.5);
  EXPECT_EQ(v->guidance.num_candidates, 8);
  EXPECT_EQ(v->guidance.schedule, PrefixSchedule::kLinear);
  EXPECT_EQ(v->inference_delay, 0);
  auto plain = Validate(Request(seam::v1::GUIDANCE_METHOD_BID));
  EXPECT_EQ(plain->guidance.beta, 5.0);
  EXPECT_EQ(plain->guidance.num_candidates, 16);
  EXPECT_EQ(plain->guidance.schedule, PrefixSchedule::kExp);
}

TEST(RequestValidatorTest, ExplicitFieldsAreKept) {
  auto r = Request(seam::v1::GUIDANCE_METHOD_BID, 40);
  r.mutable_guidance()->set_beta(0.5);
  r.mutable_guidance()->set_num_candidates(64);
  r.mutable_guidance()->set_schedule("ones");
  r.set_inference_delay(40);
  auto v = Validate(r);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(v->guidance.beta, 0.5);
  EXPECT_EQ(v->guidance.num_candidates, 64);
  EXPECT_EQ(v->guidance.schedule, PrefixSchedule::kOnes);
  EXPECT_EQ(v->inference_delay, 40);
}

TEST(RequestValidatorTest, BetaMustBePositiveAndFinite) {
  for (double beta : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    auto r = Request(seam::v1::GUIDANCE_METHOD_RTC);
    r.mutable_guidance()->set_beta(beta);
    ExpectInvalid(r, "guidance.beta");
  }
}

TEST(RequestValidatorTest, CandidatesMustBeOneToSixtyFour) {
  for (int n : {0, -3, 65}) {
    auto r = Request(seam::v1::GUIDANCE_METHOD_BID);
    r.mutable_guidance()->set_num_candidates(n);
    ExpectInvalid(r, "guidance.num_candidates");
  }
  auto one = Request(seam::v1::GUIDANCE_METHOD_BID);
  one.mutable_guidance()->set_num_candidates(1);
  EXPECT_TRUE(Validate(one).ok());
}

TEST(RequestValidatorTest, SchedulesDependOnTheMethod) {
  auto seam_exp = Request(seam::v1::GUIDANCE_METHOD_SEAM);
  seam_exp.mutable_guidance()->set_schedule("exp");
  ExpectInvalid(seam_exp, "guidance.schedule must be linear, quadratic or late for SEAM, got 'exp'");
  for (const char* name : {"linear", "quadratic", "late"}) {
    auto seam_schedule = Request(seam::v1::GUIDANCE_METHOD_SEAM);
    seam_schedule.mutable_guidance()->set_schedule(name);
    seam_schedule.mutable_guidance()->set_late_steps(2);
    auto v = Validate(seam_schedule);
    ASSERT_TRUE(v.ok()) << name << ": " << v.status().ToString();
    EXPECT_EQ(VlsTimeScheduleName(v->guidance.seam_schedule), name);
  }
  for (auto method : {seam::v1::GUIDANCE_METHOD_RTC, seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN,
                      seam::v1::GUIDANCE_METHOD_BID, seam::v1::GUIDANCE_METHOD_NONE}) {
    for (const char* name : {"exp", "linear", "ones", "zeros"}) {
      auto r = Request(method);
      r.mutable_guidance()->set_schedule(name);
      auto v = Validate(r);
      ASSERT_TRUE(v.ok()) << name << ": " << v.status().ToString();
      if (method != seam::v1::GUIDANCE_METHOD_NONE) {
        EXPECT_EQ(PrefixScheduleName(v->guidance.schedule), name);
      }
    }
    auto bad = Request(method);
    bad.mutable_guidance()->set_schedule("cosine");
    ExpectInvalid(bad, "guidance.schedule 'cosine'");
  }
}

TEST(RequestValidatorTest, SeamSchedulesAreCheckedAndNamedAndDefaultToTheServers) {
  ServiceDefaults d;
  d.row_profile = VlsRowProfile::kExponential;
  d.taper = 2.0;
  d.lambda = 0.3;
  d.gate = 0.3;
  auto plain = Validate(Request(seam::v1::GUIDANCE_METHOD_SEAM), d);
  ASSERT_TRUE(plain.ok()) << plain.status().ToString();
  EXPECT_EQ(plain->guidance.row_profile, VlsRowProfile::kExponential);
  EXPECT_DOUBLE_EQ(plain->guidance.taper, 2.0);
  EXPECT_DOUBLE_EQ(plain->guidance.gate, 0.3);
  EXPECT_DOUBLE_EQ(plain->guidance.lambda, 0.3);
  // SEAM_PAPER ignores the server's SEAM defaults, but not what the request sets.
  auto paper_request = Request(seam::v1::GUIDANCE_METHOD_SEAM_PAPER);
  paper_request.mutable_guidance()->set_window(4);
  auto paper = Validate(paper_request, d);
  ASSERT_TRUE(paper.ok()) << paper.status().ToString();
  EXPECT_EQ(paper->guidance.method, GuidanceKind::kSeam);
  EXPECT_EQ(paper->guidance.row_profile, VlsRowProfile::kFlat);
  EXPECT_DOUBLE_EQ(paper->guidance.gate, 0.0);
  EXPECT_DOUBLE_EQ(paper->guidance.lambda, 0.1);
  EXPECT_EQ(paper->guidance.window, 4);
  // Each bad value is refused naming its field.
  auto bad_profile = Request(seam::v1::GUIDANCE_METHOD_SEAM);
  bad_profile.mutable_guidance()->set_row_profile("gauss");
  ExpectInvalid(bad_profile, "guidance.row_profile");
  auto no_taper = Request(seam::v1::GUIDANCE_METHOD_SEAM);
  no_taper.mutable_guidance()->set_row_profile("cosine");
  ExpectInvalid(no_taper, "guidance.taper");
  auto bad_start = Request(seam::v1::GUIDANCE_METHOD_SEAM);
  bad_start.mutable_guidance()->set_window(4);
  bad_start.mutable_guidance()->set_window_start(4);
  ExpectInvalid(bad_start, "guidance.window_start");
  auto bad_gate = Request(seam::v1::GUIDANCE_METHOD_SEAM);
  bad_gate.mutable_guidance()->set_gate(-1.0);
  ExpectInvalid(bad_gate, "guidance.gate");
  auto late_without_steps = Request(seam::v1::GUIDANCE_METHOD_SEAM);
  late_without_steps.mutable_guidance()->set_schedule("late");
  ExpectInvalid(late_without_steps, "guidance.late_steps");
  // The paper's defaults are the struct's, and the recommended setting passes its own checks.
  EXPECT_TRUE(ValidateServiceDefaults(PaperSeamDefaults(ServiceDefaults{}), Manifest()).ok());
  EXPECT_TRUE(ValidateServiceDefaults(RecommendedSeamDefaults(ServiceDefaults{}), Manifest()).ok());
  ServiceDefaults bad = d;
  bad.taper = 0.0;
  auto refused = ValidateServiceDefaults(bad, Manifest());
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.message().find("--seam-taper"), std::string::npos);
}

TEST(RequestValidatorTest, InferenceDelayStaysWithinTheTailOrTheHorizon) {
  auto negative = Request(seam::v1::GUIDANCE_METHOD_RTC, 40);
  negative.set_inference_delay(-1);
  ExpectInvalid(negative, "inference_delay");
  auto past_tail = Request(seam::v1::GUIDANCE_METHOD_RTC, 40);
  past_tail.set_inference_delay(41);
  ExpectInvalid(past_tail, "inference_delay must be in [0, 40]");
  auto no_tail = Request(seam::v1::GUIDANCE_METHOD_RTC);
  no_tail.set_inference_delay(50);
  EXPECT_TRUE(Validate(no_tail).ok()) << "a session's tail is only known later";
  no_tail.set_inference_delay(51);
  ExpectInvalid(no_tail, "inference_delay must be in [0, 50]");
}

TEST(RequestValidatorTest, DimsMayNotRepeatWithOrWithoutATail) {
  for (int tail_rows : {0, 40}) {
    for (const char* spec : {"0,0", "2,1,2"}) {
      auto r = Request(seam::v1::GUIDANCE_METHOD_SEAM, tail_rows);
      r.mutable_guidance()->set_dims(spec);
      ExpectInvalid(r, "guidance.dims '" + std::string(spec) + "' lists dim");
    }
  }
  auto distinct = Request(seam::v1::GUIDANCE_METHOD_SEAM, 40);
  distinct.mutable_guidance()->set_dims("2,0,1");
  auto v = Validate(distinct);
  ASSERT_TRUE(v.ok()) << v.status().ToString();
  EXPECT_EQ(v->guidance.dims, (std::vector<int>{2, 0, 1}));
}

TEST(RequestValidatorTest, TensorShapesThatWouldWrapTheByteCountAreRefused) {
  // 2^24 · 2^24 · 2^16 elements wrap size_t to 0, which an empty buffer would match.
  auto r = Request(seam::v1::GUIDANCE_METHOD_NONE);
  auto* image = r.mutable_observation()->add_images();
  image->set_camera("base_0_rgb");
  auto* pixels = image->mutable_pixels();
  pixels->set_dtype(seam::v1::DATA_TYPE_UINT8);
  for (int64_t d : {int64_t{1} << 24, int64_t{1} << 24, int64_t{1} << 16}) pixels->add_shape(d);
  ExpectInvalid(r, "observation.images[0].pixels: shape [16777216, 16777216, 65536] declares more than");
  // A tail of 2^24 x 2^24 would not wrap but is as impossible; the same check names it.
  auto tail = Request(seam::v1::GUIDANCE_METHOD_SEAM);
  tail.mutable_previous_tail()->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  tail.mutable_previous_tail()->add_shape(int64_t{1} << 24);
  tail.mutable_previous_tail()->add_shape(int64_t{1} << 24);
  ExpectInvalid(tail, "previous_tail: shape [16777216, 16777216] declares more than");
}

TEST(RequestValidatorTest, ServiceDefaultsNameTheFlag) {
  ServiceDefaults d;
  EXPECT_TRUE(ValidateServiceDefaults(d, Manifest()).ok());
  d.beta = 0;
  EXPECT_NE(ValidateServiceDefaults(d, Manifest()).message().find("--rtc-beta"), std::string::npos);
  d = ServiceDefaults{};
  d.num_candidates = 100;
  EXPECT_NE(ValidateServiceDefaults(d, Manifest()).message().find("--bid-candidates"), std::string::npos);
  d = ServiceDefaults{};
  d.window = 51;
  EXPECT_NE(ValidateServiceDefaults(d, Manifest()).message().find("--window"), std::string::npos);
  d = ServiceDefaults{};
  d.dims = "elbow";
  EXPECT_NE(ValidateServiceDefaults(d, Manifest()).message().find("--dims"), std::string::npos);
  d.dims = "1,1";
  EXPECT_NE(ValidateServiceDefaults(d, Manifest()).message().find("--dims '1,1' lists dim 1 twice"), std::string::npos);
}

// The default window is the paper's M = 20 where the horizon allows it, else the horizon:
// a LIBERO bundle (H = 10) starts without --window. An explicit --window is kept as given.
TEST(ServiceDefaultsTest, AutoWindowIsThePapersCappedAtTheHorizon) {
  EXPECT_EQ(ServiceDefaults{}.window, ServiceDefaults::kAutoWindow);
  EXPECT_EQ(ResolveAutoWindow(ServiceDefaults::kAutoWindow, 50), 20);
  EXPECT_EQ(ResolveAutoWindow(ServiceDefaults::kAutoWindow, 10), 10);
  EXPECT_EQ(ResolveAutoWindow(7, 10), 7);
  BundleManifest short_horizon = Manifest();
  short_horizon.horizon = 10;
  EXPECT_TRUE(ValidateServiceDefaults(ServiceDefaults{}, short_horizon).ok());
  ServiceDefaults explicit_window;
  explicit_window.window = 20;
  EXPECT_NE(ValidateServiceDefaults(explicit_window, short_horizon).message().find("--window"), std::string::npos);
}

// The previous_tail in the model's space: the normalizer's result, row by row, and the
// bound on it. Identity stats (q01 = -1, q99 = 1, as random-weight bundles have) keep 3e38
// at 3e38, which the model cannot take: refused naming the row and dim it came from.
TEST(NormalizePreviousTailTest, NormalizesRowByRowAndRefusesValuesBeyondTheModelsRange) {
  const QuantileNormalizer identity =
      QuantileNormalizer::Create(std::vector<float>(3, -1.0f), std::vector<float>(3, 1.0f)).value();
  const std::vector<float> tail = {0.5f, -1.0f, 1.0f, 1e5f, 0.0f, -0.25f};
  Result<std::vector<float>> normalized = NormalizePreviousTail(tail, 2, identity);
  ASSERT_TRUE(normalized.ok()) << normalized.status().ToString();
  std::vector<float> expected = tail;
  ASSERT_TRUE(identity.Normalize(expected.data(), 3, "row").ok());
  ASSERT_TRUE(identity.Normalize(expected.data() + 3, 3, "row").ok());
  EXPECT_EQ(*normalized, expected);  // exactly the normalizer's values, the second row too

  std::vector<float> huge = tail;
  huge[4] = 3e38f;
  Result<std::vector<float>> refused = NormalizePreviousTail(huge, 2, identity);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(refused.status().message(),
            "previous_tail[1][1] = 3e+38 normalizes to 3e+38, outside [-1e+06, 1e+06], the range the model accepts "
            "(the bundle maps this dim's q01 -1 .. q99 1 to [-1, 1]); previous_tail is in robot units");
  huge[4] = -1.5e6f;
  EXPECT_NE(NormalizePreviousTail(huge, 2, identity).status().message().find("previous_tail[1][1] = -1.5e+06"),
            std::string::npos);

  // A result that overflows float is the normalizer's refusal, with the row in the name.
  const QuantileNormalizer constant = QuantileNormalizer::Create({0.0f, 0.0f, 0.0f}, {1.0f, 0.0f, 1.0f}).value();
  Result<std::vector<float>> overflow = NormalizePreviousTail({0.0f, 0.0f, 0.0f, 0.0f, 3e38f, 0.0f}, 2, constant);
  ASSERT_FALSE(overflow.ok());
  EXPECT_EQ(overflow.status().message().rfind("previous_tail[1][1] = ", 0), 0u) << overflow.status().message();
  EXPECT_NE(overflow.status().message().find("normalizes to a non-finite value"), std::string::npos)
      << overflow.status().message();
}

TEST(RequestValidatorTest, InitialNoiseMustLieWithinTheModelsRange) {
  seam::v1::InferRequest r = Request(seam::v1::GUIDANCE_METHOD_NONE);
  auto* noise = r.mutable_initial_noise();
  noise->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  noise->add_shape(50);
  noise->add_shape(32);
  std::vector<float> values(50 * 32, 0.5f);
  values[3] = -9e5f;  // far out, still accepted
  noise->set_data(std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float)));
  ASSERT_TRUE(Validate(r).ok()) << Validate(r).status().ToString();
  values[40] = 3e38f;
  noise->set_data(std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float)));
  ExpectInvalid(r, "initial_noise: element 40 = 3e+38 is outside [-1e+06, 1e+06]");
}

}  // namespace
}  // namespace seam
