#include "server/metrics/metrics_http_server.h"

#include <httplib.h>
#include <pthread.h>
#include <sys/socket.h>

#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <csignal>
#include <cstring>
#include <exception>
#include <thread>
#include <utility>

namespace seam {
namespace {

std::string FormatAddress(const std::string& host, int port) {
  // IPv6 literals need brackets to be read back unambiguously.
  if (host.find(':') != std::string::npos) return "[" + host + "]:" + std::to_string(port);
  return host + ":" + std::to_string(port);
}

}  // namespace

struct MetricsHttpServer::Running {
  httplib::Server server;
  std::thread listener;
  int port = 0;
  std::mutex done_mu;
  std::condition_variable done_cv;
  bool done = false;  // guarded by done_mu: the listener has returned
};

MetricsHttpServer::MetricsHttpServer(RenderFn render, HealthFn health, MetricsHttpServerOptions options)
    : render_(std::move(render)), health_(std::move(health)), options_(options) {}

MetricsHttpServer::~MetricsHttpServer() { Stop(); }

Result<int> MetricsHttpServer::Start(const std::string& host, int port) {
  std::lock_guard<std::mutex> lock(mu_);
  if (running_ != nullptr) {
    return FailedPreconditionError("metrics http server already serving on port " + std::to_string(running_->port));
  }
  if (host.empty()) return InvalidArgumentError("metrics http server: empty host");
  if (port < 0 || port > 65535) {
    return InvalidArgumentError("metrics http server: port " + std::to_string(port) + " is outside [0, 65535]");
  }
  if (!render_) return InvalidArgumentError("metrics http server: no render callback");

  auto running = std::make_unique<Running>();
  httplib::Server& server = running->server;
  const int workers = options_.worker_threads > 0 ? options_.worker_threads : 1;
  server.new_task_queue = [workers] { return new httplib::ThreadPool(workers); };
  // Replaces cpp-httplib's default, which sets SO_REUSEPORT and so lets two servers bind
  // the same live port without an error.
  server.set_socket_options([](socket_t sock) {
    int yes = 1;
    setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  const auto timeout = static_cast<time_t>(options_.timeout_seconds > 0 ? options_.timeout_seconds : 1);
  server.set_keep_alive_timeout(timeout);
  server.set_read_timeout(timeout, 0);
  server.set_write_timeout(timeout, 0);

  // The callbacks copy the functions, not `this`, so a handler never touches members
  // that Start/Stop may be changing.
  server.Get("/metrics", [render = render_, authorize = options_.authorize_metrics](const httplib::Request& req,
                                                                                    httplib::Response& res) {
    if (authorize) {
      const std::string value = req.get_header_value("Authorization");  // owns the bytes the view reads
      std::optional<std::string_view> header;
      if (req.has_header("Authorization")) header = value;
      if (!authorize(header)) {
        res.status = 401;
        res.set_header("WWW-Authenticate", "Bearer");
        res.set_content("unauthenticated\n", "text/plain; charset=utf-8");
        return;
      }
    }
    res.status = 200;
    res.set_content(render(), kMetricsContentType);
  });
  server.Get("/healthz", [health = health_](const httplib::Request&, httplib::Response& res) {
    HealthResponse response = health ? health() : HealthResponse{};
    res.status = response.http_status;
    res.set_content(response.body, "text/plain; charset=utf-8");
  });
  server.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
    res.status = 500;
    res.set_content("internal error\n", "text/plain; charset=utf-8");
  });

  errno = 0;
  int bound = -1;
  if (port == 0) {
    bound = server.bind_to_any_port(host);
  } else if (server.bind_to_port(host, port)) {
    bound = port;
  }
  if (bound < 0) {
    const int error = errno;
    std::string message = "metrics http server: cannot listen on " + FormatAddress(host, port);
    message += error != 0 ? std::string(": ") + std::strerror(error) : std::string(": bind failed (bad host?)");
    return UnavailableError(std::move(message));
  }
  running->port = bound;

  Running* raw = running.get();
  raw->listener = std::thread([raw] {
    // cpp-httplib 0.11 sends without MSG_NOSIGNAL. It checks that the peer is alive
    // before each send, but a scraper hanging up between that check and the send would
    // raise SIGPIPE and kill the whole server. SIGPIPE from send() goes to the sending
    // thread, so blocking it here (the worker pool is created on this thread and inherits
    // the mask) turns it into EPIPE for our threads only, leaving the process-wide
    // disposition to the rest of the server.
    sigset_t pipe_only;
    sigemptyset(&pipe_only);
    sigaddset(&pipe_only, SIGPIPE);
    pthread_sigmask(SIG_BLOCK, &pipe_only, nullptr);
    raw->server.listen_after_bind();
    {
      std::lock_guard<std::mutex> done_lock(raw->done_mu);
      raw->done = true;
    }
    raw->done_cv.notify_all();
  });
  running_ = std::move(running);
  return bound;
}

void MetricsHttpServer::Stop() {
  std::lock_guard<std::mutex> lock(mu_);
  if (running_ == nullptr) return;
  {
    // cpp-httplib's stop() is a no-op until the listener thread has entered its accept
    // loop, so a Stop right after Start repeats it until the listener has returned.
    std::unique_lock<std::mutex> done_lock(running_->done_mu);
    while (!running_->done) {
      running_->server.stop();
      running_->done_cv.wait_for(done_lock, std::chrono::milliseconds(5));
    }
  }
  running_->listener.join();
  running_.reset();
}

int MetricsHttpServer::port() const {
  std::lock_guard<std::mutex> lock(mu_);
  return running_ != nullptr ? running_->port : 0;
}

}  // namespace seam
