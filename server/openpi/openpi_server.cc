#include "server/openpi/openpi_server.h"

#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>
#include <msgpack.hpp>
#include <spdlog/spdlog.h>

#include <array>
#include <atomic>
#include <condition_variable>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <utility>
#include <vector>

#include "common/host_port.h"
#include "server/openpi/openpi_frames.h"
#include "server/openpi/openpi_observation.h"
#include "server/openpi/openpi_wire.h"

namespace seam {
namespace {

namespace net = boost::asio;
namespace ssl = boost::asio::ssl;
namespace beast = boost::beast;
namespace http = boost::beast::http;
namespace websocket = boost::beast::websocket;
using tcp = boost::asio::ip::tcp;
using Clock = std::chrono::steady_clock;

constexpr size_t kUpgradeRequestLimit = 16 * 1024;  // an upgrade has no body; headers only

double MillisSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// What every connection needs of the loaded model, built once it is SERVING.
struct ModelInfo {
  seam::v1::ModelMetadata metadata;
  OpenpiObservationSpec spec;
  std::string profile;
};

// The part of a connection the server's drain reaches, whatever its stream type.
class ConnectionBase {
 public:
  virtual ~ConnectionBase() = default;
  virtual void PostDrain() = 0;       // close with 1001 once no request is in flight
  virtual void PostForceClose() = 0;  // drop the TCP connection now
};

}  // namespace

struct OpenpiServer::Impl {
  OpenpiServerOptions options;
  OpenpiServerDeps deps;

  // Declared before the io_context, so they outlive it: destroying it destroys the handlers
  // it still holds, and with them connections, which unregister here.
  std::mutex mu;
  std::condition_variable changed;
  std::map<uint64_t, std::weak_ptr<ConnectionBase>> live;  // guarded by mu
  uint64_t next_id = 1;                                    // guarded by mu
  std::shared_ptr<const ModelInfo> model;                  // guarded by mu; set once ready
  std::atomic<bool> draining{false};
  std::atomic<int> upgraded{0};  // accepted WebSocket connections, for the limit
  bool stopped = false;          // the controlling thread's

  net::io_context ioc;
  std::optional<ssl::context> tls;
  tcp::acceptor acceptor{ioc};
  std::vector<std::thread> threads;
  int port = 0;

  // The model's metadata and key layout, or why there is none yet.
  Result<std::shared_ptr<const ModelInfo>> Model() {
    std::lock_guard<std::mutex> lock(mu);
    if (model) return model;
    SEAM_ASSIGN_OR_RETURN(seam::v1::ModelMetadata metadata, deps.service->Metadata());
    SEAM_ASSIGN_OR_RETURN(const OpenpiProfile profile, ParseOpenpiProfile(metadata.robot_profile()));
    const std::vector<std::string> cameras(metadata.cameras().begin(), metadata.cameras().end());
    SEAM_ASSIGN_OR_RETURN(OpenpiObservationSpec spec,
                          OpenpiObservationSpec::Create(profile, cameras, metadata.state_dim()));
    auto info =
        std::make_shared<ModelInfo>(ModelInfo{std::move(metadata), std::move(spec), OpenpiProfileName(profile)});
    model = info;
    return std::shared_ptr<const ModelInfo>(info);
  }

  uint64_t Register(std::weak_ptr<ConnectionBase> connection) {
    std::lock_guard<std::mutex> lock(mu);
    const uint64_t id = next_id++;
    live.emplace(id, std::move(connection));
    return id;
  }

  void Unregister(uint64_t id) {
    {
      std::lock_guard<std::mutex> lock(mu);
      live.erase(id);
    }
    changed.notify_all();
  }

  void ConnectionsChanged() {
    if (deps.metrics) deps.metrics->SetOpenpiConnections(upgraded.load());
  }

  // A refusal the endpoint found itself (the service counts the ones it answers).
  void CountRefusal(StatusCode code) {
    if (!deps.metrics) return;
    deps.metrics->RecordRequest(code, "unknown", RequestTimings{});
    deps.metrics->RecordProtocolRequest("openpi", code);
  }

  void Accept();
};

namespace {

using PlainWs = websocket::stream<beast::tcp_stream>;
using TlsWs = websocket::stream<beast::ssl_stream<beast::tcp_stream>>;

template <typename Ws>
class Connection final : public ConnectionBase, public std::enable_shared_from_this<Connection<Ws>> {
 public:
  template <typename... StreamArgs>
  Connection(OpenpiServer::Impl* server, StreamArgs&&... args)
      : server_(server), ws_(std::forward<StreamArgs>(args)...), episode_(server->options.session.episode_gap) {}

  ~Connection() override {
    if (counted_) {
      server_->upgraded.fetch_sub(1);
      server_->ConnectionsChanged();
    }
    if (!session_id_.empty()) (void)server_->deps.service->EndLocalSession(session_id_);
    for (const Row& row : rows_) {
      if (!row.session_id.empty()) (void)server_->deps.service->EndLocalSession(row.session_id);
    }
    if (id_ != 0) server_->Unregister(id_);
  }

  void Start() {
    id_ = server_->Register(this->weak_from_this());
    beast::get_lowest_layer(ws_).expires_after(server_->options.handshake_timeout);
    if constexpr (std::is_same_v<Ws, TlsWs>) {
      ws_.next_layer().async_handshake(ssl::stream_base::server,
                                       [self = this->shared_from_this()](beast::error_code ec) {
                                         if (ec) return;  // a failed TLS handshake: nothing to answer
                                         self->ReadUpgrade();
                                       });
    } else {
      ReadUpgrade();
    }
  }

  void PostDrain() override {
    net::post(ws_.get_executor(), [self = this->shared_from_this()] { self->OnDrain(); });
  }

  void PostForceClose() override {
    net::post(ws_.get_executor(), [self = this->shared_from_this()] {
      beast::error_code ignored;
      beast::get_lowest_layer(self->ws_).socket().close(ignored);
    });
  }

 private:
  enum class Phase { kHttp, kReading, kComputing, kWriting, kClosing };

  void ReadUpgrade() {
    parser_.emplace();
    parser_->header_limit(kUpgradeRequestLimit);
    parser_->body_limit(kUpgradeRequestLimit);
    http::async_read(ws_.next_layer(), buffer_, *parser_,
                     [self = this->shared_from_this()](beast::error_code ec, size_t) { self->OnUpgrade(ec); });
  }

  void OnUpgrade(beast::error_code ec) {
    if (ec == http::error::end_of_stream || ec == beast::error::timeout || ec == net::error::operation_aborted) return;
    if (ec) return Respond(http::status::bad_request, "not an HTTP request: " + ec.message() + "\n");
    const http::request<http::string_body>& request = parser_->get();
    const std::string target(request.target());
    const std::string path = target.substr(0, target.find('?'));
    if (!websocket::is_upgrade(request)) {
      if (path == "/healthz" && (request.method() == http::verb::get || request.method() == http::verb::head)) {
        const bool up = server_->deps.serving && server_->deps.serving();
        return Respond(up ? http::status::ok : http::status::service_unavailable, up ? "OK\n" : "NOT_SERVING\n");
      }
      return Respond(http::status::not_found,
                     "this port serves openpi's WebSocket protocol (connect with ws://) and GET /healthz\n");
    }
    std::optional<std::string_view> authorization;
    if (auto it = request.find(http::field::authorization); it != request.end()) {
      authorization = std::string_view(it->value().data(), it->value().size());
    }
    if (Status key = CheckApiKey(authorization, server_->deps.auth_token); !key.ok()) {
      server_->CountRefusal(key.code());
      return Respond(http::status::unauthorized, key.message() + "\n");
    }
    if (server_->draining.load()) {
      return Respond(http::status::service_unavailable, "the server is draining for shutdown; connect to another\n");
    }
    if (!server_->deps.serving || !server_->deps.serving()) {
      return Respond(http::status::service_unavailable, "the model is not SERVING yet; retry shortly\n");
    }
    Result<std::shared_ptr<const ModelInfo>> model = server_->Model();
    if (!model.ok()) return Respond(http::status::internal_server_error, model.status().ToString() + "\n");
    model_ = std::move(model).value();
    Result<OpenpiConnectionOptions> uri = ParseOpenpiQuery(target);
    if (!uri.ok()) return Respond(http::status::bad_request, uri.status().message() + "\n");
    Result<OpenpiConnectionSettings> settings = ResolveOpenpiSettings(
        server_->options.session, *uri, model_->metadata.default_execute_steps(), model_->metadata.horizon());
    if (!settings.ok()) return Respond(http::status::bad_request, settings.status().message() + "\n");
    settings_ = std::move(settings).value();
    episode_ = OpenpiEpisode(settings_.gap);
    if (server_->upgraded.fetch_add(1) >= server_->options.max_connections) {
      server_->upgraded.fetch_sub(1);
      return Respond(http::status::service_unavailable,
                     "too many openpi connections (" + std::to_string(server_->options.max_connections) + " open)\n");
    }
    counted_ = true;
    server_->ConnectionsChanged();
    Result<std::string> session = server_->deps.service->StartLocalSession();
    if (!session.ok()) return Respond(http::status::service_unavailable, session.status().message() + "\n");
    session_id_ = std::move(session).value();

    beast::get_lowest_layer(ws_).expires_never();
    websocket::stream_base::timeout timeouts;
    timeouts.handshake_timeout = server_->options.handshake_timeout;
    timeouts.idle_timeout = server_->options.idle_timeout;
    timeouts.keep_alive_pings = true;
    ws_.set_option(timeouts);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& response) { response.set(http::field::server, "seam-server"); }));
    ws_.read_message_max(static_cast<size_t>(server_->deps.max_message_bytes));
    ws_.async_accept(request, [self = this->shared_from_this()](beast::error_code accept_ec) {
      if (accept_ec) return;
      self->SendMetadata();
    });
  }

  // An HTTP answer before (or instead of) the upgrade; the connection ends after it.
  void Respond(http::status status, std::string body) {
    response_.emplace(status, 11);
    response_->set(http::field::server, "seam-server");
    response_->set(http::field::content_type, "text/plain");
    response_->keep_alive(false);
    response_->body() = std::move(body);
    response_->prepare_payload();
    http::async_write(ws_.next_layer(), *response_, [self = this->shared_from_this()](beast::error_code, size_t) {
      beast::error_code ignored;
      beast::get_lowest_layer(self->ws_).socket().shutdown(tcp::socket::shutdown_send, ignored);
    });
  }

  void SendMetadata() {
    OpenpiMetadataInfo info;
    info.model = &model_->metadata;
    info.keys = &model_->spec.keys();
    info.robot_profile = model_->profile;
    info.default_method = OpenpiMethodName(settings_.method.value_or(model_->metadata.default_guidance()));
    info.execute_steps = settings_.execute_steps;
    info.max_batch = server_->options.max_batch;
    Write(EncodeOpenpiMetadata(info), /*text=*/false, [](Connection& self) { self.Read(); });
  }

  template <typename Next>
  void Write(std::string frame, bool text, Next next) {
    phase_ = Phase::kWriting;
    out_ = std::move(frame);
    ws_.text(text);
    ws_.async_write(net::buffer(out_), [self = this->shared_from_this(), next](beast::error_code ec, size_t) {
      if (ec) return;  // the peer is gone; the destructor cleans up
      next(*self);
    });
  }

  void Read() {
    if (server_->draining.load()) return Close(websocket::close_code::going_away, "server shutting down");
    phase_ = Phase::kReading;
    in_.clear();
    ws_.async_read(in_, [self = this->shared_from_this()](beast::error_code ec, size_t) { self->OnRead(ec); });
  }

  void OnRead(beast::error_code ec) {
    if (ec) {
      // message_too_big: Beast has already closed with 1009; anything else is the peer
      // leaving, a timeout or our own close.
      if (ec == websocket::error::message_too_big) {
        server_->CountRefusal(StatusCode::kResourceExhausted);
        // The client may still be sending the frame: closing now would reset the connection
        // under it (EPIPE) and lose the 1009 it is owed. Read and drop what it sends until
        // it closes, for a bounded time.
        beast::get_lowest_layer(ws_).expires_after(std::chrono::seconds(3));
        return Linger();
      }
      return;
    }
    arrival_ = Clock::now();
    if (!ws_.got_binary()) {
      return Fail(InvalidArgumentError("expected a binary frame holding a msgpack map (openpi's protocol), got a text "
                                       "frame"),
                  true);
    }
    const auto data = in_.cdata();
    Result<msgpack::object_handle> handle =
        UnpackOpenpiFrame(std::string_view(static_cast<const char*>(data.data()), data.size()));
    if (!handle.ok()) {
      return Fail(InvalidArgumentError(handle.status().message() + "; openpi clients send one msgpack map per frame"),
                  true);
    }
    Result<OpenpiDecodedFrame> frame = model_->spec.DecodeFrame(handle->get(), server_->options.max_batch);
    if (!frame.ok()) return Fail(frame.status(), true);
    if (frame->batched) return OnBatch(std::move(frame->rows));
    OpenpiDecoded decoded = std::move(frame->rows.front());
    const bool had_chunk = episode_.last_chunk_id() != 0;
    boundary_ = episode_.Next(decoded.observation.prompt(), decoded.seam.reset, arrival_);
    if (boundary_ != OpenpiBoundary::kContinue && had_chunk) {
      // A new episode in a fresh server session: the old one's last chunk is never joined.
      (void)server_->deps.service->EndLocalSession(session_id_);
      Result<std::string> session = server_->deps.service->StartLocalSession();
      if (!session.ok()) {
        session_id_.clear();
        return Fail(session.status(), false);
      }
      session_id_ = std::move(session).value();
    }
    Result<seam::v1::InferRequest> request = BuildOpenpiInferRequest(
        std::move(decoded), settings_, session_id_, episode_.last_chunk_id(), model_->metadata.horizon(),
        "openpi-" + std::to_string(id_) + "-" + std::to_string(++calls_));
    if (!request.ok()) return Fail(request.status(), true);

    phase_ = Phase::kComputing;
    auto call = std::make_unique<LocalInferCall>();
    call->request = std::move(request).value();
    call->protocol = "openpi";
    // No cancellation: the protocol has no pending read while a request computes, so a
    // client that leaves is seen when the result is written.
    call->done = [self = this->shared_from_this()](const Status& status, seam::v1::InferResponse& response) {
      net::post(self->ws_.get_executor(),
                [self, status, response = std::move(response)]() mutable { self->OnResult(status, response); });
    };
    server_->deps.service->SubmitInfer(std::move(call));
  }

  void OnResult(const Status& status, const seam::v1::InferResponse& response) {
    if (!status.ok()) {
      if (status.code() == StatusCode::kUnavailable && server_->draining.load()) {
        return Close(websocket::close_code::going_away, "server shutting down");
      }
      return Fail(status, false);
    }
    OpenpiResultTiming timing;
    timing.infer_ms = MillisSince(arrival_);
    timing.prev_total_ms = prev_total_ms_;
    const uint64_t chunk_id = response.chunk_id();
    std::string frame = EncodeOpenpiResult(response, timing, OpenpiBoundaryName(boundary_));
    Write(std::move(frame), /*text=*/false, [chunk_id](Connection& self) {
      const Clock::time_point sent = Clock::now();
      self.prev_total_ms_ = std::chrono::duration<double, std::milli>(sent - self.arrival_).count();
      self.episode_.ChunkSent(chunk_id, sent);
      self.Read();
    });
  }

  // A batched frame. Every row's request is built against copies of the rows' episodes
  // first, so a refusal (a bad seam/method, seam/executed past H) leaves every row as it
  // was; only then do the episodes move and the sessions of rows starting fresh renew.
  void OnBatch(std::vector<OpenpiDecoded> decoded) {
    const size_t n = decoded.size();
    std::vector<OpenpiEpisode> episodes;
    std::vector<OpenpiBoundary> boundaries;
    std::vector<bool> renew;  // the row needs a new server session
    std::vector<seam::v1::InferRequest> requests;
    const uint64_t call = ++calls_;
    for (size_t i = 0; i < n; ++i) {
      OpenpiEpisode episode = i < rows_.size() ? rows_[i].episode : OpenpiEpisode(settings_.gap);
      const bool had_chunk = episode.last_chunk_id() != 0;
      const OpenpiBoundary boundary = episode.Next(decoded[i].observation.prompt(), decoded[i].seam.reset, arrival_);
      // The session id is filled in below, once nothing can be refused any more.
      Result<seam::v1::InferRequest> request = BuildOpenpiInferRequest(
          std::move(decoded[i]), settings_, "pending", episode.last_chunk_id(), model_->metadata.horizon(),
          "openpi-" + std::to_string(id_) + "-" + std::to_string(call) + "-" + std::to_string(i));
      if (!request.ok()) return Fail(request.status().WithContext("batch[" + std::to_string(i) + "]"), true);
      renew.push_back(i >= rows_.size() || (boundary != OpenpiBoundary::kContinue && had_chunk));
      episodes.push_back(std::move(episode));
      boundaries.push_back(boundary);
      requests.push_back(std::move(request).value());
    }

    // Rows past this batch's size end their episodes.
    for (size_t i = n; i < rows_.size(); ++i) (void)server_->deps.service->EndLocalSession(rows_[i].session_id);
    if (rows_.size() > n) rows_.erase(rows_.begin() + static_cast<std::ptrdiff_t>(n), rows_.end());
    for (size_t i = 0; i < n; ++i) {
      if (renew[i]) {
        // A new episode in a fresh server session: the old one's last chunk is never joined.
        if (i < rows_.size()) (void)server_->deps.service->EndLocalSession(rows_[i].session_id);
        Result<std::string> session = server_->deps.service->StartLocalSession();
        if (!session.ok()) {
          if (i < rows_.size()) rows_[i].session_id.clear();  // ended above; the connection closes
          return Fail(session.status().WithContext("batch[" + std::to_string(i) + "]"), false);
        }
        if (i < rows_.size()) {
          rows_[i].session_id = std::move(session).value();
        } else {
          rows_.push_back(Row{episodes[i], std::move(session).value(), boundaries[i]});
        }
      }
      rows_[i].episode = std::move(episodes[i]);
      rows_[i].boundary = boundaries[i];
      requests[i].mutable_session()->set_session_id(rows_[i].session_id);
    }

    phase_ = Phase::kComputing;
    batch_.responses.assign(n, seam::v1::InferResponse());
    batch_.statuses.assign(n, Status::Ok());
    batch_.pending = n;
    for (size_t i = 0; i < n; ++i) {
      auto row_call = std::make_unique<LocalInferCall>();
      row_call->request = std::move(requests[i]);
      row_call->protocol = "openpi";
      row_call->done = [self = this->shared_from_this(), i](const Status& status, seam::v1::InferResponse& response) {
        net::post(self->ws_.get_executor(), [self, i, status, response = std::move(response)]() mutable {
          self->OnRowResult(i, status, std::move(response));
        });
      };
      server_->deps.service->SubmitInfer(std::move(row_call));
    }
  }

  // One row's answer; the frame's reply goes once every row has one.
  void OnRowResult(size_t row, const Status& status, seam::v1::InferResponse response) {
    batch_.statuses[row] = status;
    batch_.responses[row] = std::move(response);
    if (--batch_.pending > 0) return;
    for (size_t i = 0; i < batch_.statuses.size(); ++i) {
      const Status& s = batch_.statuses[i];
      if (s.ok()) continue;
      if (s.code() == StatusCode::kUnavailable && server_->draining.load()) {
        return Close(websocket::close_code::going_away, "server shutting down");
      }
      return Fail(s.WithContext("batch[" + std::to_string(i) + "]"), false);
    }
    OpenpiResultTiming timing;
    timing.infer_ms = MillisSince(arrival_);
    timing.prev_total_ms = prev_total_ms_;
    std::vector<std::string> episodes;
    std::vector<uint64_t> chunks;
    for (size_t i = 0; i < rows_.size(); ++i) {
      // A row's first request: the connection's name for it would mislead for rows added later.
      episodes.push_back(rows_[i].boundary == OpenpiBoundary::kFirst ? "first request of the row"
                                                                     : OpenpiBoundaryName(rows_[i].boundary));
      chunks.push_back(batch_.responses[i].chunk_id());
    }
    std::string frame = EncodeOpenpiBatchResult(batch_.responses, episodes, timing);
    batch_.responses.clear();
    Write(std::move(frame), /*text=*/false, [chunks = std::move(chunks)](Connection& self) {
      const Clock::time_point sent = Clock::now();
      self.prev_total_ms_ = std::chrono::duration<double, std::milli>(sent - self.arrival_).count();
      for (size_t i = 0; i < chunks.size() && i < self.rows_.size(); ++i)
        self.rows_[i].episode.ChunkSent(chunks[i], sent);
      self.Read();
    });
  }

  // openpi's error: the message as a text frame, then close 1011. `count`: a refusal the
  // endpoint found itself (the service counted its own).
  void Linger() {
    beast::get_lowest_layer(ws_).async_read_some(net::buffer(linger_buffer_),
                                                 [self = this->shared_from_this()](beast::error_code ec, size_t) {
                                                   if (!ec) return self->Linger();
                                                   beast::error_code ignored;
                                                   beast::get_lowest_layer(self->ws_).socket().close(ignored);
                                                 });
  }

  void Fail(const Status& status, bool count) {
    if (count) server_->CountRefusal(status.code());
    Write(status.ToString(), /*text=*/true,
          [](Connection& self) { self.Close(websocket::close_code::internal_error, "error"); });
  }

  void Close(websocket::close_code code, const char* reason) {
    phase_ = Phase::kClosing;
    ws_.async_close(websocket::close_reason(code, reason), [self = this->shared_from_this()](beast::error_code) {
      beast::error_code ignored;
      beast::get_lowest_layer(self->ws_).socket().close(ignored);
    });
  }

  void OnDrain() {
    switch (phase_) {
      case Phase::kHttp: {
        beast::error_code ignored;
        beast::get_lowest_layer(ws_).socket().close(ignored);
        break;
      }
      case Phase::kReading:
        // Waiting for the client's next observation: nothing is lost by closing now; the
        // pending read ends with `closed`.
        Close(websocket::close_code::going_away, "server shutting down");
        break;
      case Phase::kComputing:
      case Phase::kWriting:
      case Phase::kClosing: break;  // Read() sees the drain once the result is sent
    }
  }

  OpenpiServer::Impl* server_;
  Ws ws_;
  uint64_t id_ = 0;
  Phase phase_ = Phase::kHttp;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::optional<http::response<http::string_body>> response_;
  beast::flat_buffer in_;
  std::array<char, 16384> linger_buffer_{};  // what a refused client still sends (Linger)
  std::string out_;
  std::shared_ptr<const ModelInfo> model_;
  OpenpiConnectionSettings settings_;
  OpenpiEpisode episode_;
  OpenpiBoundary boundary_ = OpenpiBoundary::kFirst;
  std::string session_id_;
  // Batched frames: row i's environment (its episode and server session), and the frame
  // in flight.
  struct Row {
    OpenpiEpisode episode;
    std::string session_id;
    OpenpiBoundary boundary = OpenpiBoundary::kFirst;
  };
  std::vector<Row> rows_;
  struct PendingBatch {
    std::vector<seam::v1::InferResponse> responses;
    std::vector<Status> statuses;
    size_t pending = 0;
  };
  PendingBatch batch_;
  bool counted_ = false;
  uint64_t calls_ = 0;
  Clock::time_point arrival_;
  std::optional<double> prev_total_ms_;
};

Result<ssl::context> MakeTlsContext(const TlsFiles& files) {
  if (files.cert_file.empty() || files.key_file.empty()) {
    return InvalidArgumentError("--tls-cert and --tls-key go together (the openpi endpoint serves wss:// with them)");
  }
  ssl::context context(ssl::context::tls_server);
  boost::system::error_code ec;
  context.set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 | ssl::context::no_sslv3 |
                          ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1,
                      ec);
  context.use_certificate_chain_file(files.cert_file, ec);
  if (ec) return InvalidArgumentError("--tls-cert '" + files.cert_file + "': " + ec.message());
  context.use_private_key_file(files.key_file, ssl::context::pem, ec);
  if (ec) return InvalidArgumentError("--tls-key '" + files.key_file + "': " + ec.message());
  if (!files.client_ca_file.empty()) {
    context.load_verify_file(files.client_ca_file, ec);
    if (ec) return InvalidArgumentError("--tls-client-ca '" + files.client_ca_file + "': " + ec.message());
    context.set_verify_mode(ssl::verify_peer | ssl::verify_fail_if_no_peer_cert);
  }
  return context;
}

}  // namespace

void OpenpiServer::Impl::Accept() {
  acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
    if (ec) {
      if (ec == net::error::operation_aborted || !acceptor.is_open()) return;  // closed by Drain
      spdlog::warn("openpi endpoint: accept failed: {}", ec.message());
    } else if (tls) {
      auto connection = std::make_shared<Connection<TlsWs>>(this, std::move(socket), *tls);
      connection->Start();
    } else {
      auto connection = std::make_shared<Connection<PlainWs>>(this, std::move(socket));
      connection->Start();
    }
    if (!draining.load()) Accept();
  });
}

OpenpiServer::OpenpiServer(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}

OpenpiServer::~OpenpiServer() { Drain(std::chrono::milliseconds(0)); }

int OpenpiServer::port() const { return impl_->port; }

int OpenpiServer::active_connections() const { return impl_->upgraded.load(); }

Result<std::unique_ptr<OpenpiServer>> OpenpiServer::Start(const OpenpiServerOptions& options, OpenpiServerDeps deps) {
  if (deps.service == nullptr) return InvalidArgumentError("the openpi endpoint needs the policy service");
  if (options.max_connections < 1) return InvalidArgumentError("--openpi-max-connections must be at least 1");
  if (options.io_threads < 1) return InvalidArgumentError("the openpi endpoint needs at least one I/O thread");
  if (options.max_batch < 1) return InvalidArgumentError("--openpi-max-batch must be at least 1");
  SEAM_ASSIGN_OR_RETURN(const HostPort host_port,
                        SplitHostPort(options.listen, "--openpi-listen '" + options.listen + "' is not HOST:PORT", 0));
  auto impl = std::make_shared<Impl>();
  impl->options = options;
  impl->deps = std::move(deps);
  if (impl->deps.tls.enabled()) {
    SEAM_ASSIGN_OR_RETURN(ssl::context context, MakeTlsContext(impl->deps.tls));
    impl->tls.emplace(std::move(context));
  }
  beast::error_code ec;
  const net::ip::address address =
      net::ip::make_address(host_port.host == "localhost" ? "127.0.0.1" : host_port.host, ec);
  if (ec)
    return InvalidArgumentError("--openpi-listen '" + options.listen + "': '" + host_port.host +
                                "' is not an IP address");
  const tcp::endpoint endpoint(address, static_cast<uint16_t>(host_port.port));
  impl->acceptor.open(endpoint.protocol(), ec);
  if (!ec) impl->acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(endpoint, ec);
  if (!ec) impl->acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return UnavailableError("cannot listen on " + options.listen + " for openpi clients: " + ec.message());
  impl->port = impl->acceptor.local_endpoint().port();
  impl->Accept();
  for (int i = 0; i < options.io_threads; ++i) impl->threads.emplace_back([raw = impl.get()] { raw->ioc.run(); });
  spdlog::info("openpi WebSocket endpoint on {}://{}:{} (GET /healthz on the same port{})", impl->tls ? "wss" : "ws",
               host_port.host, impl->port, impl->deps.auth_token.empty() ? "" : "; Api-Key required");
  return std::unique_ptr<OpenpiServer>(new OpenpiServer(std::move(impl)));
}

void OpenpiServer::BeginDrain() {
  Impl& s = *impl_;
  if (s.stopped || s.draining.exchange(true)) return;
  net::post(s.ioc, [&s] {
    beast::error_code ignored;
    s.acceptor.close(ignored);
  });
  std::vector<std::shared_ptr<ConnectionBase>> open;
  {
    std::lock_guard<std::mutex> lock(s.mu);
    for (auto& [id, weak] : s.live) {
      if (auto c = weak.lock()) open.push_back(std::move(c));
    }
  }
  for (auto& c : open) c->PostDrain();
}

void OpenpiServer::Drain(std::chrono::milliseconds timeout) {
  Impl& s = *impl_;
  if (s.stopped) return;
  const auto deadline = Clock::now() + timeout;
  BeginDrain();
  std::vector<std::shared_ptr<ConnectionBase>> open;
  {
    std::unique_lock<std::mutex> lock(s.mu);
    s.changed.wait_until(lock, deadline, [&s] { return s.live.empty(); });
    for (auto& [id, weak] : s.live) {
      if (auto c = weak.lock()) open.push_back(std::move(c));
    }
  }
  // Whatever is left at the deadline is dropped; give the I/O threads a moment to do it.
  for (auto& c : open) c->PostForceClose();
  open.clear();
  {
    std::unique_lock<std::mutex> lock(s.mu);
    s.changed.wait_for(lock, std::chrono::seconds(1), [&s] { return s.live.empty(); });
  }
  s.ioc.stop();
  for (auto& t : s.threads) {
    if (t.joinable()) t.join();
  }
  s.stopped = true;
}

}  // namespace seam
