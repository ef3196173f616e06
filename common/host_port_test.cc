#include "common/host_port.h"

#include <gtest/gtest.h>

namespace seam {
namespace {

TEST(SplitHostPortTest, HostAndPort) {
  auto hp = SplitHostPort("127.0.0.1:50051", "target");
  ASSERT_TRUE(hp.ok()) << hp.status().ToString();
  EXPECT_EQ(hp->host, "127.0.0.1");
  EXPECT_EQ(hp->port, 50051);
  EXPECT_FALSE(hp->bracketed);

  auto named = SplitHostPort("robot-server.local:1", "target");
  ASSERT_TRUE(named.ok());
  EXPECT_EQ(named->host, "robot-server.local");
  EXPECT_EQ(named->port, 1);
}

TEST(SplitHostPortTest, BracketedIpv6LosesItsBrackets) {
  auto hp = SplitHostPort("[::1]:9464", "--metrics '[::1]:9464'");
  ASSERT_TRUE(hp.ok()) << hp.status().ToString();
  EXPECT_EQ(hp->host, "::1");
  EXPECT_EQ(hp->port, 9464);
  EXPECT_TRUE(hp->bracketed);
}

TEST(SplitHostPortTest, PortZeroOnlyWhenAllowed) {
  EXPECT_FALSE(SplitHostPort("127.0.0.1:0", "target").ok());
  auto listener = SplitHostPort("127.0.0.1:0", "--metrics", 0);
  ASSERT_TRUE(listener.ok());
  EXPECT_EQ(listener->port, 0);
  EXPECT_TRUE(SplitHostPort("0.0.0.0:65535", "--metrics", 0).ok());
}

TEST(SplitHostPortTest, ErrorsNameTheAddressAndTheReason) {
  struct Case {
    const char* address;
    const char* expected;
  };
  const Case cases[] = {
      {"nonsense", "x: expected host:port"},
      {":50051", "x: empty host"},
      {"a/b:1", "x: a host may not contain '/'"},
      {"host:", "x: port '' is not in 1..65535"},
      {"host:65536", "port '65536'"},
      {"host:123456", "port '123456'"},
      {"host:12a", "port '12a'"},
      {"host:-1", "port '-1'"},
      {"::1:5000", "x: must be host:port or [ipv6]:port"},
      {"dns:///x:1", "x: must be host:port or [ipv6]:port"},
      {"[::1:5000", "x: '[' without a closing ']'"},
      {"[::1]5000", "x: expected [address]:port"},
      {"[]:5000", "x: empty host"},
  };
  for (const Case& c : cases) {
    auto hp = SplitHostPort(c.address, "x");
    ASSERT_FALSE(hp.ok()) << c.address;
    EXPECT_EQ(hp.status().code(), StatusCode::kInvalidArgument) << c.address;
    EXPECT_NE(hp.status().message().find(c.expected), std::string::npos) << c.address << ": " << hp.status().message();
  }
}

}  // namespace
}  // namespace seam
