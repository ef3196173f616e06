#include "server/openpi/openpi_session.h"

#include <gtest/gtest.h>

namespace seam {
namespace {

using std::chrono::milliseconds;

TEST(OpenpiQueryTest, ReadsEveryOptionAndIgnoresThePath) {
  Result<OpenpiConnectionOptions> o =
      ParseOpenpiQuery("/any/path?method=rtc-nojac&execute=5&lambda=0.25&window=8&dims=0%2C1&steps=4&gap_ms=150");
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  EXPECT_EQ(o->method, "rtc-nojac");
  EXPECT_EQ(o->execute, 5);
  EXPECT_DOUBLE_EQ(*o->lambda, 0.25);
  EXPECT_EQ(o->window, 8);
  EXPECT_EQ(o->dims, "0,1");
  EXPECT_EQ(o->steps, 4);
  EXPECT_EQ(o->gap, milliseconds(150));
  Result<OpenpiConnectionOptions> none = ParseOpenpiQuery("/");
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->method.has_value());
  EXPECT_FALSE(none->execute.has_value());
}

TEST(OpenpiQueryTest, RefusalsNameTheOption) {
  const std::pair<const char*, const char*> cases[] = {
      {"/?methd=seam", "'methd'"},        {"/?method=smooth", "smooth"},  {"/?execute=-1", "'execute'"},
      {"/?execute=5x", "'execute'"},      {"/?lambda=0.7", "'lambda'"},   {"/?lambda=nan", "'lambda'"},
      {"/?window=0", "'window'"},         {"/?steps=", "'steps'"},        {"/?dims=", "'dims'"},
      {"/?execute=1&execute=2", "twice"}, {"/?method=%zz", "hex digits"},
  };
  for (const auto& [target, fragment] : cases) {
    Result<OpenpiConnectionOptions> o = ParseOpenpiQuery(target);
    ASSERT_FALSE(o.ok()) << target;
    EXPECT_EQ(o.status().code(), StatusCode::kInvalidArgument) << target;
    EXPECT_NE(o.status().message().find(fragment), std::string::npos) << target << ": " << o.status().message();
  }
}

TEST(OpenpiSettingsTest, KComesFromTheUriThenTheFlagThenTheBundle) {
  OpenpiSessionDefaults defaults;
  OpenpiConnectionOptions uri;
  EXPECT_EQ(ResolveOpenpiSettings(defaults, uri, 10, 50)->execute_steps, 10);
  defaults.execute_steps = 5;
  EXPECT_EQ(ResolveOpenpiSettings(defaults, uri, 10, 50)->execute_steps, 5);
  uri.execute = 7;
  EXPECT_EQ(ResolveOpenpiSettings(defaults, uri, 10, 50)->execute_steps, 7);
  uri.execute = 51;
  Result<OpenpiConnectionSettings> too_many = ResolveOpenpiSettings(defaults, uri, 10, 50);
  ASSERT_FALSE(too_many.ok());
  EXPECT_NE(too_many.status().message().find("'execute'"), std::string::npos);
  EXPECT_EQ(ResolveOpenpiSettings(defaults, {}, 10, 50)->gap, defaults.episode_gap);
}

TEST(OpenpiEpisodeTest, EachBoundaryRuleStartsAFreshEpisode) {
  using Clock = OpenpiEpisode::Clock;
  const Clock::time_point t0 = Clock::now();
  OpenpiEpisode e(milliseconds(100));
  EXPECT_EQ(e.Next("pick", false, t0), OpenpiBoundary::kFirst);
  e.ChunkSent(7, t0);
  EXPECT_EQ(e.last_chunk_id(), 7u);
  EXPECT_EQ(e.Next("pick", false, t0 + milliseconds(50)), OpenpiBoundary::kContinue);
  EXPECT_EQ(e.last_chunk_id(), 7u) << "a continuing request keeps the chunk to join";
  e.ChunkSent(8, t0 + milliseconds(60));
  EXPECT_EQ(e.Next("pick", false, t0 + milliseconds(161)), OpenpiBoundary::kIdleGap);
  EXPECT_EQ(e.last_chunk_id(), 0u);
  e.ChunkSent(9, t0 + milliseconds(170));
  EXPECT_EQ(e.Next("place", false, t0 + milliseconds(180)), OpenpiBoundary::kPromptChanged);
  e.ChunkSent(10, t0 + milliseconds(190));
  EXPECT_EQ(e.Next("place", true, t0 + milliseconds(200)), OpenpiBoundary::kReset);
  EXPECT_EQ(e.last_chunk_id(), 0u);
  e.ChunkSent(11, t0 + milliseconds(210));
  // The gap runs from the last result sent, not from the last request.
  EXPECT_EQ(e.Next("place", false, t0 + milliseconds(300)), OpenpiBoundary::kContinue);
}

TEST(OpenpiRequestTest, BuildsTheSessionProgressAndGuidance) {
  OpenpiDecoded decoded;
  decoded.observation.set_prompt("pick");
  decoded.seam.seed = 42;
  OpenpiConnectionSettings settings;
  settings.method = seam::v1::GUIDANCE_METHOD_SEAM;
  settings.execute_steps = 5;
  settings.lambda = 0.2;
  settings.window = 8;
  settings.steps = 4;
  Result<seam::v1::InferRequest> r = BuildOpenpiInferRequest(decoded, settings, "s-1", 17, 50, "openpi-1-2");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->observation().prompt(), "pick");
  EXPECT_EQ(r->guidance().method(), seam::v1::GUIDANCE_METHOD_SEAM);
  EXPECT_DOUBLE_EQ(r->guidance().lambda(), 0.2);
  EXPECT_EQ(r->guidance().window(), 8);
  EXPECT_EQ(r->num_steps(), 4);
  EXPECT_EQ(r->seed(), 42u);
  EXPECT_EQ(r->session().session_id(), "s-1");
  EXPECT_EQ(r->session().chunk_id(), 17u);
  EXPECT_EQ(r->session().executed_actions(), 5);
  EXPECT_EQ(r->request_id(), "openpi-1-2");

  // seam/executed overrides K; seam/method overrides the connection's method.
  decoded.seam.executed = 12;
  decoded.seam.method = "baseline";
  r = BuildOpenpiInferRequest(decoded, settings, "s-1", 17, 50, "x");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->session().executed_actions(), 12);
  EXPECT_EQ(r->guidance().method(), seam::v1::GUIDANCE_METHOD_NONE);

  // A new episode: the session's first chunk, nothing executed.
  r = BuildOpenpiInferRequest(decoded, settings, "s-2", 0, 50, "x");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->session().chunk_id(), 0u);
  EXPECT_EQ(r->session().executed_actions(), 0);

  decoded.seam.method = "nope";
  r = BuildOpenpiInferRequest(decoded, settings, "s-1", 17, 50, "x");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("seam/method"), std::string::npos);
  decoded.seam.method.reset();
  decoded.seam.executed = 51;
  r = BuildOpenpiInferRequest(decoded, settings, "s-1", 17, 50, "x");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("seam/executed"), std::string::npos);
}

}  // namespace
}  // namespace seam
