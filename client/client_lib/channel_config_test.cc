#include "client/client_lib/channel_config.h"

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(ChannelConfigTest, OneTargetPassesThroughUntouched) {
  for (const std::string target :
       {"localhost:50051", "dns:///policy.local:50051", "unix:/tmp/seam.sock", "ipv4:10.0.0.1:1,10.0.0.2:2"}) {
    auto plan = PlanChannel({target});
    ASSERT_TRUE(plan.ok()) << plan.status().ToString();
    EXPECT_EQ(plan->target, target);
    EXPECT_EQ(plan->probe_targets, std::vector<std::string>{target});
  }
}

TEST(ChannelConfigTest, SeveralIpv4TargetsBecomeOneStaticList) {
  auto plan = PlanChannel({"127.0.0.1:5001", "10.1.2.3:5002"});
  ASSERT_TRUE(plan.ok()) << plan.status().ToString();
  EXPECT_EQ(plan->target, "ipv4:127.0.0.1:5001,10.1.2.3:5002");
  EXPECT_EQ(plan->probe_targets, (std::vector<std::string>{"127.0.0.1:5001", "10.1.2.3:5002"}));
}

TEST(ChannelConfigTest, SeveralIpv6TargetsKeepTheirBrackets) {
  auto plan = PlanChannel({"[::1]:5001", "[fe80::1]:5002"});
  ASSERT_TRUE(plan.ok()) << plan.status().ToString();
  EXPECT_EQ(plan->target, "ipv6:[::1]:5001,[fe80::1]:5002");
}

TEST(ChannelConfigTest, LocalhostIsResolvedOnce) {
  auto plan = PlanChannel({"localhost:5001", "127.0.0.1:5002"});
  ASSERT_TRUE(plan.ok()) << plan.status().ToString();
  EXPECT_EQ(plan->target, "ipv4:127.0.0.1:5001,127.0.0.1:5002");
  EXPECT_EQ(plan->probe_targets.front(), "localhost:5001");
}

TEST(ChannelConfigTest, MixedFamiliesAreRefused) {
  auto plan = PlanChannel({"127.0.0.1:5001", "[::1]:5002"});
  ASSERT_FALSE(plan.ok());
  EXPECT_EQ(plan.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(plan.status().message().find("IPv4"), std::string::npos);
}

TEST(ChannelConfigTest, MalformedTargetsAreNamed) {
  struct Case {
    std::vector<std::string> targets;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {{}, "at least one"},
      {{""}, "targets[0]"},
      {{"127.0.0.1:1", "nocolon"}, "targets[1] 'nocolon': expected host:port"},
      {{"127.0.0.1:1", "127.0.0.1:99999"}, "port '99999'"},
      {{"127.0.0.1:1", "127.0.0.1:"}, "port ''"},
      {{"127.0.0.1:1", "dns:///x:1"}, "targets[1]"},
      {{"127.0.0.1:1", "::1:5000"}, "targets[1]"},
      {{"127.0.0.1:1", "[::1:5000"}, "closing"},
      {{"127.0.0.1:1", "[127.0.0.1]:5000"}, "not IPv6"},
  };
  for (const Case& c : cases) {
    auto plan = PlanChannel(c.targets);
    ASSERT_FALSE(plan.ok()) << c.expected;
    EXPECT_EQ(plan.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(plan.status().message().find(c.expected), std::string::npos) << plan.status().message();
  }
}

TEST(ChannelConfigTest, ServiceConfigSelectsRoundRobinAndHealthChecking) {
  EXPECT_EQ(ServiceConfigJson(true, ""), R"({"loadBalancingConfig":[{"round_robin":{}}],)"
                                         R"("healthCheckConfig":{"serviceName":""}})");
  EXPECT_EQ(ServiceConfigJson(false, "x"), R"({"loadBalancingConfig":[{"round_robin":{}}]})");
  EXPECT_EQ(ServiceConfigJson(true, "a\"b"), R"({"loadBalancingConfig":[{"round_robin":{}}],)"
                                             R"("healthCheckConfig":{"serviceName":"a\"b"}})");
}

}  // namespace
}  // namespace seam
