#include "tools/seam_eval/method_spec.h"

#include <set>

#include <gtest/gtest.h>

namespace seam::eval {
namespace {

// The metadata a bifurcation server would send: the methods it offers with their defaults.
seam::v1::ModelMetadata Metadata() {
  seam::v1::ModelMetadata m;
  m.set_horizon(50);
  m.set_real_action_dim(3);
  m.set_default_execute_steps(10);
  (*m.mutable_dim_groups())["position"].add_dims(0);
  (*m.mutable_dim_groups())["position"].add_dims(1);
  (*m.mutable_dim_groups())["gripper"].add_dims(2);
  auto add = [&m](const std::string& name) -> seam::v1::GuidanceDefaults& {
    seam::v1::GuidanceDefaults* d = m.add_guidance_methods();
    d->set_name(name);
    return *d;
  };
  add("baseline");
  seam::v1::GuidanceDefaults& seam = add("seam");
  seam.set_lambda(0.1);
  seam.set_window(20);
  seam.set_dims("all");
  seam::v1::GuidanceDefaults& rtc = add("rtc");
  rtc.set_beta(5);
  rtc.set_schedule("exp");
  seam::v1::GuidanceDefaults& bid = add("bid");
  bid.set_num_candidates(16);
  bid.set_schedule("exp");
  // Last, so the indices above stay the tests' (the server lists it right after "seam").
  seam::v1::GuidanceDefaults& paper = add("seam-paper");
  paper.set_lambda(0.1);
  paper.set_window(20);
  paper.set_dims("all");
  paper.set_schedule("linear");
  paper.set_row_profile("flat");
  return m;
}

::testing::AssertionResult FailsNaming(const Status& status, const std::string& fragment) {
  if (status.ok()) return ::testing::AssertionFailure() << "expected an error naming " << fragment;
  if (status.message().find(fragment) == std::string::npos) {
    return ::testing::AssertionFailure() << "'" << status.message() << "' does not name '" << fragment << "'";
  }
  return ::testing::AssertionSuccess();
}

TEST(MethodSpecTest, ParsesEveryMethodWithItsParameters) {
  Result<std::vector<MethodSpec>> specs = ParseMethodList(
      "baseline, seam:lambda=0.05,dims=position,window=20,rtc:beta=5,schedule=linear,"
      "rtc-nojac,bid:n=8,act-te:k=0.02");
  ASSERT_TRUE(specs.ok()) << specs.status().ToString();
  ASSERT_EQ(specs->size(), 6u);
  const std::vector<MethodSpec>& s = *specs;
  EXPECT_EQ(s[0].kind, MethodKind::kBaseline);
  EXPECT_EQ(s[0].key, "baseline");
  EXPECT_EQ(s[1].kind, MethodKind::kSeam);
  EXPECT_EQ(s[1].key, "seam:lambda=0.05,dims=position,window=20");
  EXPECT_DOUBLE_EQ(*s[1].lambda, 0.05);
  EXPECT_EQ(*s[1].window, 20);
  EXPECT_EQ(s[1].dims, "position");
  EXPECT_EQ(s[2].kind, MethodKind::kRtc);
  EXPECT_DOUBLE_EQ(*s[2].beta, 5.0);
  EXPECT_EQ(s[2].schedule, "linear");
  EXPECT_EQ(s[3].kind, MethodKind::kRtcNoJacobian);
  EXPECT_FALSE(s[3].beta.has_value());
  EXPECT_EQ(s[4].kind, MethodKind::kBid);
  EXPECT_EQ(*s[4].num_candidates, 8);
  EXPECT_EQ(s[5].kind, MethodKind::kActTe);
  EXPECT_DOUBLE_EQ(*s[5].ensemble_k, 0.02);
}

TEST(MethodSpecTest, DimIndicesAreJoinedByPlusAndSentWithCommas) {
  Result<MethodSpec> spec = ParseMethodSpec("seam:dims=0+2");
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  EXPECT_EQ(spec->dims, "0,2");
  EXPECT_EQ(ToGuidanceParams(*spec).dims(), "0,2");
  EXPECT_TRUE(FailsNaming(ParseMethodSpec("seam:dims=0++2").status(), "'dims=0++2'"));
  EXPECT_TRUE(FailsNaming(ParseMethodSpec("seam:dims=pos+1").status(), "'dims=pos+1'"));
}

TEST(MethodSpecTest, GuidanceParamsCarryOnlyWhatWasGiven) {
  Result<MethodSpec> seam = ParseMethodSpec("seam:lambda=0.2");
  ASSERT_TRUE(seam.ok());
  const seam::v1::GuidanceParams p = ToGuidanceParams(*seam);
  EXPECT_EQ(p.method(), seam::v1::GUIDANCE_METHOD_SEAM);
  EXPECT_DOUBLE_EQ(p.lambda(), 0.2);
  EXPECT_FALSE(p.has_window());
  EXPECT_TRUE(p.dims().empty());
  Result<MethodSpec> act = ParseMethodSpec("act-te");
  ASSERT_TRUE(act.ok());
  EXPECT_EQ(ToGuidanceParams(*act).method(), seam::v1::GUIDANCE_METHOD_NONE);
  Result<MethodSpec> bid = ParseMethodSpec("bid:n=4,schedule=ones");
  ASSERT_TRUE(bid.ok());
  EXPECT_EQ(ToGuidanceParams(*bid).num_candidates(), 4);
  EXPECT_EQ(ToGuidanceParams(*bid).schedule(), "ones");
  EXPECT_EQ(ToGuidanceParams(*bid).method(), seam::v1::GUIDANCE_METHOD_BID);
}

struct BadList {
  const char* list;
  const char* named;  // what the error must name
};

class MethodSpecErrorTest : public ::testing::TestWithParam<BadList> {};

TEST_P(MethodSpecErrorTest, ErrorNamesTheBadToken) {
  const Result<std::vector<MethodSpec>> specs = ParseMethodList(GetParam().list);
  EXPECT_EQ(specs.status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(FailsNaming(specs.status(), GetParam().named));
}

INSTANTIATE_TEST_SUITE_P(
    Lists, MethodSpecErrorTest,
    ::testing::Values(BadList{"baseline,sema", "unknown method 'sema'"}, BadList{"seam:lambda=0.7", "'lambda=0.7'"},
                      BadList{"seam:lambda=abc", "'abc' is not a number"}, BadList{"seam:window=0", "'window=0'"},
                      BadList{"seam:window=2.5", "'2.5' is not an integer"}, BadList{"seam:beta=5", "'beta=5'"},
                      BadList{"rtc:beta=0", "'beta=0'"}, BadList{"rtc:schedule=cosine", "'schedule=cosine'"},
                      BadList{"bid:n=65", "'n=65'"}, BadList{"act-te:k=-1", "'k=-1'"},
                      BadList{"baseline:k=1", "baseline takes no parameters"},
                      BadList{"lambda=0.1,seam", "'lambda=0.1' comes before any method"},
                      BadList{"seam,lambda=0.1", "'lambda=0.1' follows 'seam'"},
                      BadList{"seam:lambda=0.1,lambda=0.2", "'lambda' is given twice"},
                      BadList{"seam:", "':' must be followed"}, BadList{"baseline,,seam", "empty entry"},
                      BadList{"seam,seam", "'seam' is listed twice"}, BadList{"", "empty"}),
    [](const ::testing::TestParamInfo<BadList>& param) { return "Case" + std::to_string(param.index); });

TEST(MethodSpecTest, AblationGridsAreThePapers) {
  const std::vector<MethodSpec> lambda_dims = AblationSpecs(Ablation::kLambdaDims);
  ASSERT_EQ(lambda_dims.size(), 8u);
  EXPECT_EQ(lambda_dims[0].key, "seam:lambda=0.05,dims=all,window=20");
  EXPECT_EQ(lambda_dims[7].key, "seam:lambda=0.2,dims=position,window=20");
  for (const MethodSpec& s : lambda_dims) EXPECT_EQ(*s.window, 20);
  const std::vector<MethodSpec> window = AblationSpecs(Ablation::kWindow);
  ASSERT_EQ(window.size(), 10u);
  for (size_t i = 0; i < window.size(); ++i) {
    EXPECT_EQ(*window[i].window, static_cast<int>(2 * (i + 1)));
    EXPECT_DOUBLE_EQ(*window[i].lambda, 0.1);
    EXPECT_EQ(window[i].dims, "all");
  }
  Result<std::vector<Ablation>> parsed = ParseAblationList("window,lambda-dims");
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(*parsed, (std::vector<Ablation>{Ablation::kWindow, Ablation::kLambdaDims}));
  EXPECT_TRUE(FailsNaming(ParseAblationList("lambda").status(), "unknown ablation 'lambda'"));
}

TEST(MethodSpecTest, ResolveFillsTheServersDefaultsAndChecksTheModel) {
  const seam::v1::ModelMetadata metadata = Metadata();
  Result<EffectiveParams> seam = ResolveParams(*ParseMethodSpec("seam:window=8"), metadata);
  ASSERT_TRUE(seam.ok()) << seam.status().ToString();
  EXPECT_DOUBLE_EQ(seam->lambda, 0.1);
  EXPECT_EQ(seam->window, 8);
  EXPECT_EQ(seam->dims, "all");
  Result<EffectiveParams> act = ResolveParams(*ParseMethodSpec("act-te"), metadata);
  ASSERT_TRUE(act.ok());
  EXPECT_DOUBLE_EQ(act->ensemble_k, kDefaultEnsembleK);

  const Status missing = ResolveParams(*ParseMethodSpec("rtc-nojac"), metadata).status();
  EXPECT_EQ(missing.code(), StatusCode::kFailedPrecondition);
  EXPECT_TRUE(FailsNaming(missing, "'rtc-nojac'"));
  EXPECT_TRUE(FailsNaming(missing, "baseline, seam, rtc, bid"));
  EXPECT_TRUE(
      FailsNaming(ResolveParams(*ParseMethodSpec("seam:dims=rotation"), metadata).status(), "no dim group 'rotation'"));
  EXPECT_TRUE(FailsNaming(ResolveParams(*ParseMethodSpec("seam:dims=0+3"), metadata).status(), "dim 3"));
  EXPECT_TRUE(FailsNaming(ResolveParams(*ParseMethodSpec("seam:window=51"), metadata).status(), "window 51"));

  seam::v1::ModelMetadata no_baseline = metadata;
  no_baseline.mutable_guidance_methods()->DeleteSubrange(0, 1);
  EXPECT_TRUE(FailsNaming(ResolveParams(*ParseMethodSpec("act-te"), no_baseline).status(),
                          "needs the server method 'baseline'"));
}

TEST(MethodSpecTest, PlanMergesAblationPointsThatEqualARequestedRow) {
  Result<std::vector<MethodSpec>> requested = ParseMethodList("baseline,seam,rtc");
  ASSERT_TRUE(requested.ok());
  Result<EvalPlan> plan = BuildEvalPlan(*requested, {Ablation::kLambdaDims, Ablation::kWindow}, 50, 20, Metadata());
  ASSERT_TRUE(plan.ok()) << plan.status().ToString();
  // 3 requested + 8 lambda-dims points + 10 windows, less the two points equal to "seam"
  // (lambda 0.1, all dims, M 20 is in both grids); the grids' baseline is "baseline".
  ASSERT_EQ(plan->methods.size(), 3u + 8u + 10u - 2u);
  const PlannedMethod& baseline = plan->methods[0];
  EXPECT_EQ(baseline.groups, (std::vector<std::string>{"main", "lambda-dims", "window"}));
  EXPECT_EQ(baseline.episodes_per_task, 50);
  const PlannedMethod& seam = plan->methods[1];
  EXPECT_EQ(seam.spec.key, "seam");
  EXPECT_EQ(seam.groups, (std::vector<std::string>{"main", "lambda-dims", "window"}));
  EXPECT_EQ(plan->methods[2].groups, (std::vector<std::string>{"main"}));
  for (size_t i = 3; i < plan->methods.size(); ++i) {
    EXPECT_EQ(plan->methods[i].episodes_per_task, 20) << plan->methods[i].spec.key;
    EXPECT_EQ(plan->methods[i].groups.size(), 1u) << plan->methods[i].spec.key;
    EXPECT_NE(plan->methods[i].spec.key, "seam:lambda=0.1,dims=all,window=20");
  }

  // Without the main rows the grids bring their own baseline.
  Result<EvalPlan> only = BuildEvalPlan({}, {Ablation::kWindow}, 50, 20, Metadata());
  ASSERT_TRUE(only.ok());
  ASSERT_EQ(only->methods.size(), 11u);
  EXPECT_EQ(only->methods[0].spec.key, "baseline");
  EXPECT_EQ(only->methods[0].episodes_per_task, 20);
}

TEST(ModelVersionsTest, ParsesPositiveVersionsOnceEach) {
  Result<std::vector<int64_t>> versions = ParseModelVersions("12, 13");
  ASSERT_TRUE(versions.ok()) << versions.status().ToString();
  EXPECT_EQ(*versions, (std::vector<int64_t>{12, 13}));
  EXPECT_EQ(*ParseModelVersions("7"), std::vector<int64_t>{7});
  for (const char* bad : {"", "0", "-1", "+3", "12,", "12,,13", "v12", "1.5", "99999999999999999999"}) {
    const Result<std::vector<int64_t>> parsed = ParseModelVersions(bad);
    EXPECT_EQ(parsed.status().code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_TRUE(FailsNaming(parsed.status(), "--model-versions")) << bad;
  }
  EXPECT_TRUE(FailsNaming(ParseModelVersions("12,13,12").status(), "version 12 is listed twice"));
}

TEST(ModelVersionsTest, VersionedKeysAppendTheVersionAndCannotBeWritten) {
  EXPECT_EQ(VersionedKey("seam", 12), "seam@v12");
  EXPECT_EQ(VersionedKey("seam:lambda=0.05,dims=position", 3), "seam:lambda=0.05,dims=position@v3");
  // The grammar has no '@', so no written spec reads like a versioned key.
  EXPECT_FALSE(ParseMethodList("seam@v12").ok());
  EXPECT_FALSE(ParseMethodList("baseline,seam:lambda=0.05@v12").ok());
}

TEST(ModelVersionsTest, PlanRunsEveryRowOncePerVersionAgainstItsMetadata) {
  seam::v1::ModelMetadata v12 = Metadata();
  seam::v1::ModelMetadata v13 = Metadata();
  v13.mutable_guidance_methods(1)->set_lambda(0.2);  // v13's SEAM default differs
  const std::vector<MethodSpec> specs = *ParseMethodList("baseline,seam,seam:window=4");
  Result<EvalPlan> plan = BuildVersionedPlan(specs, {Ablation::kWindow}, 30, 5, {{12, v12}, {13, v13}});
  ASSERT_TRUE(plan.ok()) << plan.status().ToString();
  // Each version's plan is the one BuildEvalPlan makes against that version alone. v13's
  // SEAM default (0.2) no longer equals the window grid's lambda = 0.1, so there "seam" and
  // "seam:window=4" stay apart from the grid's M = 20 and M = 4 points: two rows more.
  Result<EvalPlan> one12 = BuildEvalPlan(specs, {Ablation::kWindow}, 30, 5, v12);
  Result<EvalPlan> one13 = BuildEvalPlan(specs, {Ablation::kWindow}, 30, 5, v13);
  ASSERT_TRUE(one12.ok() && one13.ok());
  const size_t rows = one12->methods.size();
  ASSERT_EQ(one13->methods.size(), rows + 2);
  ASSERT_EQ(plan->methods.size(), rows + one13->methods.size());
  std::set<std::string> keys;
  for (size_t i = 0; i < plan->methods.size(); ++i) {
    const bool first = i < rows;
    const PlannedMethod& row = plan->methods[i];
    const PlannedMethod& alone = first ? one12->methods[i] : one13->methods[i - rows];
    EXPECT_EQ(row.spec.key, alone.spec.key + (first ? "@v12" : "@v13"));
    EXPECT_EQ(row.model_version, first ? 12 : 13);
    EXPECT_EQ(row.groups, alone.groups);
    EXPECT_EQ(row.episodes_per_task, alone.episodes_per_task);
    EXPECT_TRUE(row.params == alone.params);
    keys.insert(row.spec.key);
  }
  EXPECT_EQ(keys.size(), plan->methods.size());  // every key unique
  EXPECT_EQ(plan->methods[0].spec.key, "baseline@v12");
  EXPECT_EQ(plan->methods[rows].spec.key, "baseline@v13");
  EXPECT_EQ(plan->methods[rows + 2].spec.key, "seam:window=4@v13");  // the --methods rows come first in each
  // Each version's defaults fill its own rows.
  EXPECT_DOUBLE_EQ(plan->methods[1].params.lambda, 0.1);
  EXPECT_DOUBLE_EQ(plan->methods[rows + 1].params.lambda, 0.2);
  EXPECT_EQ(&MetadataFor(*plan, plan->methods[rows + 1], v12), &plan->version_metadata.at(13));
  EXPECT_DOUBLE_EQ(MetadataFor(*plan, plan->methods[rows + 1], v12).guidance_methods(1).lambda(), 0.2);
  PlannedMethod unpinned;
  EXPECT_EQ(&MetadataFor(*plan, unpinned, v12), &v12);

  // A version that cannot run a method is named.
  seam::v1::ModelMetadata no_seam = Metadata();
  no_seam.mutable_guidance_methods()->DeleteSubrange(1, 1);
  const Result<EvalPlan> refused = BuildVersionedPlan(specs, {}, 30, 5, {{12, v12}, {14, no_seam}});
  EXPECT_EQ(refused.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_TRUE(FailsNaming(refused.status(), "model version 14"));
}

}  // namespace
}  // namespace seam::eval
