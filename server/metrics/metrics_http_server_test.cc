#include "server/metrics/metrics_http_server.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <string>
#include <vector>

#include "server/metrics/exposition_format_test_util.h"
#include "server/metrics/metrics_registry.h"

namespace seam {
namespace {

constexpr const char* kHost = "127.0.0.1";

httplib::Client ClientFor(int port) {
  httplib::Client client(kHost, port);
  client.set_connection_timeout(2, 0);
  client.set_read_timeout(2, 0);
  return client;
}

class MetricsHttpServerTest : public ::testing::Test {
 protected:
  MetricsHttpServerTest() {
    counter_ = registry_.AddCounter("t_requests_total", "Requests.", {"code"}).value()->WithLabels({"OK"}).value();
    registry_.AddHistogram("t_latency_seconds", "Latency.", {}, {0.01, 0.1})
        .value()
        ->WithLabels({})
        .value()
        ->Observe(0.05);
    registry_.AddGauge("t_label_escapes", "Escapes.", {"v"}).value()->WithLabels({"a\"b\\c\nd"}).value()->Set(1);
  }

  MetricsHttpServer::RenderFn Render() {
    return [this] { return registry_.RenderPrometheusText(); };
  }

  MetricsRegistry registry_;
  prometheus::Counter* counter_ = nullptr;
};

TEST_F(MetricsHttpServerTest, ServesMetricsInExpositionFormat) {
  MetricsHttpServer server(Render());
  const Result<int> port = server.Start(kHost, 0);
  ASSERT_TRUE(port.ok()) << port.status().ToString();
  EXPECT_GT(port.value(), 0);
  EXPECT_EQ(server.port(), port.value());
  counter_->Increment(5);

  httplib::Client client = ClientFor(port.value());
  const httplib::Result res = client.Get("/metrics");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/plain; version=0.0.4; charset=utf-8");
  EXPECT_EQ(res->body, registry_.RenderPrometheusText());

  std::string error;
  const auto parsed = metrics_test::ParseExposition(res->body, &error);
  ASSERT_TRUE(parsed.has_value()) << error << "\n" << res->body;
  EXPECT_EQ(parsed->Value("t_requests_total", {{"code", "OK"}}), 5.0);
  EXPECT_EQ(parsed->Value("t_label_escapes", {{"v", "a\"b\\c\nd"}}), 1.0);
  EXPECT_EQ(parsed->Value("t_latency_seconds_bucket", {{"le", "0.1"}}), 1.0);
  EXPECT_EQ(parsed->types.at("t_latency_seconds"), "histogram");
}

TEST_F(MetricsHttpServerTest, GuardedMetricsNeedTheCredentialButHealthzStaysOpen) {
  MetricsHttpServerOptions options;
  options.authorize_metrics = [](std::optional<std::string_view> header) {
    return header.has_value() && *header == "Bearer s3cret";
  };
  MetricsHttpServer server(Render(), nullptr, options);
  const int port = server.Start(kHost, 0).value();
  httplib::Client client = ClientFor(port);
  httplib::Result res = client.Get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 401);
  EXPECT_EQ(res->get_header_value("WWW-Authenticate"), "Bearer");
  EXPECT_EQ(res->body.find("t_requests_total"), std::string::npos);
  res = client.Get("/metrics", {{"Authorization", "Bearer wrong"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 401);
  res = client.Get("/metrics", {{"Authorization", "Bearer s3cret"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->body, registry_.RenderPrometheusText());
  res = client.Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(MetricsHttpServerTest, CompressesForScrapersThatAskAndStillParses) {
  MetricsHttpServer server(Render());
  const int port = server.Start(kHost, 0).value();
  httplib::Client client = ClientFor(port);
  const httplib::Result res = client.Get("/metrics", {{"Accept-Encoding", "gzip"}});
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), MetricsHttpServer::kMetricsContentType);
  EXPECT_EQ(res->body, registry_.RenderPrometheusText());  // the client decompresses
}

TEST_F(MetricsHttpServerTest, HealthzAnswersTheCallbacksStatusAndBody) {
  std::atomic<bool> ready{false};
  MetricsHttpServer server(Render(), [&ready] {
    return ready ? HealthResponse{200, "serving\n"} : HealthResponse{503, "warming up\n"};
  });
  const int port = server.Start(kHost, 0).value();
  httplib::Client client = ClientFor(port);
  httplib::Result res = client.Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 503);
  EXPECT_EQ(res->body, "warming up\n");
  ready = true;
  res = client.Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->body, "serving\n");
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/plain; charset=utf-8");
}

TEST_F(MetricsHttpServerTest, DefaultHealthIsOkAndUnknownPathsAre404) {
  MetricsHttpServer server(Render());
  const int port = server.Start(kHost, 0).value();
  httplib::Client client = ClientFor(port);
  httplib::Result res = client.Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->body, "ok");
  res = client.Get("/nope");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  res = client.Head("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(MetricsHttpServerTest, ThrowingCallbackGives500AndServerKeepsServing) {
  MetricsHttpServer server([]() -> std::string { throw std::runtime_error("render broke"); });
  const int port = server.Start(kHost, 0).value();
  httplib::Client client = ClientFor(port);
  httplib::Result res = client.Get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 500);
  res = client.Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(MetricsHttpServerTest, PortInUseIsAClearError) {
  MetricsHttpServer first(Render());
  const int port = first.Start(kHost, 0).value();
  MetricsHttpServer second(Render());
  const Result<int> again = second.Start(kHost, port);
  ASSERT_FALSE(again.ok());
  EXPECT_EQ(again.status().code(), StatusCode::kUnavailable);
  const std::string address = std::string(kHost) + ":" + std::to_string(port);
  EXPECT_NE(again.status().message().find(address), std::string::npos) << again.status().ToString();
  EXPECT_NE(again.status().message().find("in use"), std::string::npos) << again.status().ToString();
  EXPECT_EQ(second.port(), 0);
  // The first server is unaffected.
  httplib::Client client = ClientFor(port);
  ASSERT_TRUE(client.Get("/healthz"));
}

TEST_F(MetricsHttpServerTest, RejectsBadArgumentsAndASecondStart) {
  MetricsHttpServer server(Render());
  EXPECT_EQ(server.Start(kHost, -1).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(server.Start(kHost, 65536).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(server.Start("", 0).status().code(), StatusCode::kInvalidArgument);
  // TEST-NET-1: a numeric address this machine does not have (no DNS involved).
  // TEST-NET-1: a numeric address this machine does not have, so no DNS is involved.
  EXPECT_EQ(server.Start("192.0.2.1", 0).status().code(), StatusCode::kUnavailable);
  ASSERT_TRUE(server.Start(kHost, 0).ok());
  EXPECT_EQ(server.Start(kHost, 0).status().code(), StatusCode::kFailedPrecondition);
}

TEST_F(MetricsHttpServerTest, StopIsIdempotentAndTheServerCanRestart) {
  MetricsHttpServer server(Render());
  server.Stop();  // before any Start
  const int port = server.Start(kHost, 0).value();
  server.Stop();
  server.Stop();
  EXPECT_EQ(server.port(), 0);
  httplib::Client client = ClientFor(port);
  client.set_connection_timeout(0, 200000);
  EXPECT_FALSE(client.Get("/metrics"));  // nobody listens any more

  // SO_REUSEADDR: the same port binds again at once.
  const Result<int> restarted = server.Start(kHost, port);
  ASSERT_TRUE(restarted.ok()) << restarted.status().ToString();
  EXPECT_TRUE(ClientFor(port).Get("/metrics"));
}

TEST_F(MetricsHttpServerTest, StopRightAfterStartNeverHangs) {
  MetricsHttpServer server(Render());
  for (int i = 0; i < 20; ++i) {
    ASSERT_TRUE(server.Start(kHost, 0).ok());
    server.Stop();
  }
}

TEST_F(MetricsHttpServerTest, StopReturnsPromptlyWithAKeepAliveClientConnected) {
  MetricsHttpServerOptions options;
  options.timeout_seconds = 1;
  MetricsHttpServer server(Render(), nullptr, options);
  const int port = server.Start(kHost, 0).value();
  httplib::Client client = ClientFor(port);
  client.set_keep_alive(true);
  ASSERT_TRUE(client.Get("/metrics"));  // the connection stays open
  const auto start = std::chrono::steady_clock::now();
  server.Stop();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_LT(seconds, 2.5);
}

TEST_F(MetricsHttpServerTest, AScraperHangingUpMidResponseDoesNotKillTheProcess) {
  // A large body, and clients that read part of it and reset the connection: the
  // server's writes then fail. cpp-httplib sends without MSG_NOSIGNAL, so a SIGPIPE that
  // reached the process (the race is narrow; see metrics_http_server.cc) would kill it.
  const std::string big(8 << 20, 'x');
  MetricsHttpServer server([&big] { return big; });
  const int port = server.Start(kHost, 0).value();
  for (int i = 0; i < 3; ++i) {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    ASSERT_GE(fd, 0);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<uint16_t>(port));
    ASSERT_EQ(inet_pton(AF_INET, kHost, &address.sin_addr), 1);
    ASSERT_EQ(connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof(address)), 0);
    const std::string request = "GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n";
    ASSERT_EQ(send(fd, request.data(), request.size(), 0), static_cast<ssize_t>(request.size()));
    std::vector<char> part(1 << 16);
    size_t got = 0;
    while (got < part.size()) {  // the server is mid-body now
      const ssize_t n = recv(fd, part.data() + got, part.size() - got, 0);
      ASSERT_GT(n, 0);
      got += static_cast<size_t>(n);
    }
    linger reset{1, 0};  // close with RST, not FIN
    setsockopt(fd, SOL_SOCKET, SO_LINGER, &reset, sizeof(reset));
    close(fd);
  }
  // Still alive and serving.
  const httplib::Result res = ClientFor(port).Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(MetricsHttpServerTest, DestructorStops) {
  int port = 0;
  {
    MetricsHttpServer server(Render());
    port = server.Start(kHost, 0).value();
  }
  // Bindable again means the listener and its socket are gone.
  MetricsHttpServer next(Render());
  EXPECT_TRUE(next.Start(kHost, port).ok());
}

}  // namespace
}  // namespace seam
