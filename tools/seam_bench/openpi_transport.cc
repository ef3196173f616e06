#include "tools/seam_bench/openpi_transport.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <cmath>
#include <cstdint>
#include <set>
#include <utility>
#include <vector>

#include "client/client_lib/tensor_codec.h"
#include "proto/guidance_methods.h"
#include "server/openpi/openpi_wire.h"

namespace seam::load {
namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = boost::beast::http;
namespace websocket = boost::beast::websocket;
using tcp = boost::asio::ip::tcp;
using Clock = std::chrono::steady_clock;

// Beast masks a client's frames through a buffer of this size, one write per buffer: the
// default 4 KiB would take ~110 writes for three 224x224 images, 64 KiB takes 7.
constexpr size_t kWriteBufferBytes = 64 * 1024;
// How long the destructor waits for the server to answer the close handshake.
constexpr std::chrono::milliseconds kCloseTimeout{1000};

// A proto tensor as openpi's ndarray map, its bytes as they are (little-endian, C order).
void PackTensor(MsgpackPacker& p, const seam::v1::Tensor& tensor, std::string_view dtype) {
  PackNumpyArray(p, dtype, std::vector<int64_t>(tensor.shape().begin(), tensor.shape().end()), tensor.data());
}

// NumPy's dtype string of a proto dtype; nullptr for none.
const char* NumpyDtypeOf(seam::v1::DataType dtype) {
  switch (dtype) {
    case seam::v1::DATA_TYPE_UINT8: return "|u1";
    case seam::v1::DATA_TYPE_FLOAT32: return "<f4";
    case seam::v1::DATA_TYPE_FLOAT64: return "<f8";
    case seam::v1::DATA_TYPE_INT64: return "<i8";
    default: return nullptr;
  }
}

// The names docs/openpi.md gives the methods ("seam/method", the URI's method=), from
// proto/guidance_methods.h; nullptr for UNSPECIFIED and unknown values. The table's names
// are string literals, so data() ends in a NUL.
const char* MethodName(seam::v1::GuidanceMethod method) {
  const GuidanceMethodInfo* m = FindGuidanceMethod(method);
  return m != nullptr ? m->name.data() : nullptr;
}

seam::v1::GuidanceMethod MethodFromName(std::string_view name) {
  const GuidanceMethodInfo* m = FindServerGuidanceMethod(name);
  return m != nullptr ? m->method : seam::v1::GUIDANCE_METHOD_UNSPECIFIED;
}

// What openpi's observation cannot carry is refused, so that a benchmark never measures a
// request other than the one it built.
Status CheckCarriable(const seam::v1::InferRequest& r) {
  constexpr char kWhy[] = " cannot travel over openpi: ";
  if (r.prior_case() == seam::v1::InferRequest::kPreviousTail) {
    return InvalidArgumentError(std::string("previous_tail") + kWhy +
                                "the connection is the session (the server joins each request to the chunk it sent "
                                "last, K = the URI's execute)");
  }
  if (r.prior_case() == seam::v1::InferRequest::kSession) {
    return InvalidArgumentError(std::string("session") + kWhy + "the connection is the session");
  }
  if (r.noise_case() == seam::v1::InferRequest::kInitialNoise) {
    return InvalidArgumentError(std::string("initial_noise") + kWhy + "openpi carries a seed only (seam/seed)");
  }
  if (r.has_num_steps()) return InvalidArgumentError(std::string("num_steps") + kWhy + "set it in the URI (steps=)");
  if (r.has_inference_delay()) {
    return InvalidArgumentError(std::string("inference_delay") + kWhy + "openpi's observation has no such key");
  }
  const seam::v1::GuidanceParams& g = r.guidance();
  if (g.has_lambda() || g.has_window() || !g.dims().empty() || !g.schedule().empty() || g.has_beta() ||
      g.has_num_candidates()) {
    return InvalidArgumentError(std::string("guidance parameters") + kWhy +
                                "only the method goes per request (lambda, window, dims and steps go in the URI)");
  }
  if (g.method() != seam::v1::GUIDANCE_METHOD_UNSPECIFIED && MethodName(g.method()) == nullptr) {
    return InvalidArgumentError("guidance.method " + std::to_string(static_cast<int>(g.method())) + kWhy +
                                "openpi names baseline, seam, rtc, rtc-nojac and bid only");
  }
  return Status::Ok();
}

Status PackObservation(const seam::v1::InferRequest& r, MsgpackPacker& p) {
  SEAM_RETURN_IF_ERROR(CheckCarriable(r));
  const seam::v1::Observation& obs = r.observation();
  std::set<std::string> cameras;
  for (int i = 0; i < obs.images_size(); ++i) {
    const seam::v1::CameraImage& image = obs.images(i);
    const std::string field = "observation.images[" + std::to_string(i) + "]";
    if (image.camera().empty()) return InvalidArgumentError(field + ": no camera name");
    if (!cameras.insert(image.camera()).second) {
      return InvalidArgumentError(field + ": camera '" + image.camera() + "' sent twice");
    }
    if (image.content_case() != seam::v1::CameraImage::kPixels) {
      return InvalidArgumentError(field + " (" + image.camera() +
                                  "): openpi carries raw pixel arrays, not encoded images");
    }
    SEAM_RETURN_IF_ERROR(ValidateTensor(image.pixels(), field + ".pixels"));
    SEAM_RETURN_IF_ERROR(CheckShape(image.pixels(), {kAnyDim, kAnyDim, 3}, field + ".pixels"));
    if (image.pixels().dtype() != seam::v1::DATA_TYPE_UINT8) {
      return InvalidArgumentError(field + ".pixels: uint8 expected, got " +
                                  std::string(DataTypeName(image.pixels().dtype())));
    }
  }
  const char* state_dtype = nullptr;
  if (obs.has_state()) {
    SEAM_RETURN_IF_ERROR(ValidateTensor(obs.state(), "observation.state"));
    state_dtype = NumpyDtypeOf(obs.state().dtype());
  }
  const bool has_method = r.guidance().method() != seam::v1::GUIDANCE_METHOD_UNSPECIFIED;
  const bool has_seed = r.noise_case() == seam::v1::InferRequest::kSeed;

  p.pack_map(static_cast<uint32_t>(obs.images_size() + (state_dtype != nullptr) + 1 + has_method + has_seed));
  for (const seam::v1::CameraImage& image : obs.images()) {
    PackMsgpackStr(p, "observation/" + image.camera());
    PackTensor(p, image.pixels(), "|u1");
  }
  if (state_dtype != nullptr) {
    PackMsgpackStr(p, "observation/state");
    PackTensor(p, obs.state(), state_dtype);
  }
  PackMsgpackStr(p, "prompt");
  PackMsgpackStr(p, obs.prompt());
  if (has_method) {
    PackMsgpackStr(p, "seam/method");
    PackMsgpackStr(p, MethodName(r.guidance().method()));
  }
  if (has_seed) {
    PackMsgpackStr(p, "seam/seed");
    p.pack_uint64(r.seed());
  }
  return Status::Ok();
}

Status PackBatch(const std::vector<seam::v1::InferRequest>& requests, msgpack::sbuffer* out) {
  if (requests.empty()) return InvalidArgumentError("an openpi batch needs at least one request");
  MsgpackPacker p(out);
  PackOpenpiBatchHead(p, static_cast<uint32_t>(requests.size()));
  for (size_t i = 0; i < requests.size(); ++i) {
    SEAM_RETURN_IF_ERROR(PackObservation(requests[i], p).WithContext("batch[" + std::to_string(i) + "]"));
  }
  return Status::Ok();
}

// Row `row` of a decoded result as the InferResponse the load tester reads: its actions
// [H, D], chunk id, guidance report and the timing openpi carries.
Result<seam::v1::InferResponse> ResponseOf(const OpenpiResultFrame& frame, size_t row) {
  const std::vector<int64_t>& shape = frame.action_shape;
  const size_t first = frame.batched ? 1 : 0;
  seam::v1::InferResponse response;
  seam::v1::Tensor* actions = response.mutable_actions();
  actions->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  actions->add_shape(shape[first]);
  actions->add_shape(shape[first + 1]);
  const size_t bytes = static_cast<size_t>(shape[first]) * static_cast<size_t>(shape[first + 1]) * sizeof(float);
  actions->set_data(frame.actions.data() + row * bytes, bytes);
  const OpenpiResultRow& r = frame.rows[row];
  response.set_chunk_id(r.chunk_id);
  response.mutable_timing()->set_total_us(std::llround(frame.infer_ms * 1000.0));
  response.mutable_timing()->set_batch_size(r.model_batch);
  seam::v1::GuidanceReport* g = response.mutable_guidance();
  g->set_requested(MethodFromName(r.seam.requested));
  g->set_applied(MethodFromName(r.seam.applied));
  g->set_skipped_reason(r.seam.skipped_reason);
  g->set_lambda(r.seam.lambda);
  g->set_window(r.seam.window);
  return response;
}

// ---------------------------------------------------------------------------------------
// The connection

std::string BufferText(const beast::flat_buffer& buffer) {
  const auto data = buffer.cdata();
  return std::string(static_cast<const char*>(data.data()), data.size());
}

Status HttpRefusal(unsigned status, const std::string& body) {
  std::string text = body;
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
  const std::string message = "openpi upgrade refused (HTTP " + std::to_string(status) + "): " + text;
  switch (status) {
    case 400: return InvalidArgumentError(message);
    case 401: return UnauthenticatedError(message);
    case 403: return Status(StatusCode::kPermissionDenied, message);
    case 503: return UnavailableError(message);
    default: return Status(StatusCode::kUnknown, message);
  }
}

}  // namespace

struct OpenpiTransport::Impl {
  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  beast::flat_buffer in;
  msgpack::sbuffer out;
  OpenpiServerInfo info;
  bool open = false;
  std::string closed_why = "never connected";

  // Runs the one operation just started to its completion (or its timeout): the caller's
  // thread is the I/O thread, so Beast's async timeouts serve a blocking client.
  void Run() {
    ioc.restart();
    ioc.run();
  }

  void Drop(const Status& why) {
    open = false;
    closed_why = why.ToString();
    beast::get_lowest_layer(ws).close();
  }

  Status TransportError(const beast::error_code& ec, const std::string& what) {
    if (ec == beast::error::timeout) return DeadlineExceededError("openpi: " + what + ": timed out");
    if (ec == websocket::error::closed) {
      const websocket::close_reason& reason = ws.reason();
      return UnavailableError(
          "openpi: " + what + ": the server closed the connection (code " +
          std::to_string(static_cast<int>(reason.code)) +
          (reason.reason.empty() ? "" : ", " + std::string(reason.reason.data(), reason.reason.size())) + ")");
    }
    return UnavailableError("openpi: " + what + ": " + ec.message());
  }

  // Sends `out` and reads the answer, both within `timeout`; the answer's bytes, or the
  // failure, after which the connection is dropped.
  Result<std::string> Exchange(std::chrono::milliseconds timeout) {
    beast::tcp_stream& stream = beast::get_lowest_layer(ws);
    // One deadline for the send and the answer: the read and write timers share it.
    stream.expires_after(timeout);
    beast::error_code ec;
    ws.async_write(net::buffer(out.data(), out.size()), [&ec](beast::error_code e, size_t) { ec = e; });
    Run();
    Status status = ec ? TransportError(ec, "sending the observation") : ReadFrame("waiting for the result");
    stream.expires_never();
    if (!status.ok()) {
      Drop(status);
      return status;
    }
    return BufferText(in);
  }

  // Reads one frame into `in`; a text frame is the server's error.
  Status ReadFrame(const std::string& what) {
    in.clear();
    beast::error_code ec;
    ws.async_read(in, [&ec](beast::error_code e, size_t) { ec = e; });
    Run();
    if (ec) return TransportError(ec, what);
    if (ws.got_text()) return OpenpiErrorStatus(BufferText(in));
    return Status::Ok();
  }
};

Result<std::string> EncodeOpenpiObservation(const seam::v1::InferRequest& request) {
  msgpack::sbuffer buffer;
  MsgpackPacker p(&buffer);
  SEAM_RETURN_IF_ERROR(PackObservation(request, p));
  return std::string(buffer.data(), buffer.size());
}

Result<std::string> EncodeOpenpiBatchObservation(const std::vector<seam::v1::InferRequest>& requests) {
  msgpack::sbuffer buffer;
  SEAM_RETURN_IF_ERROR(PackBatch(requests, &buffer));
  return std::string(buffer.data(), buffer.size());
}

Result<seam::v1::InferResponse> DecodeOpenpiResult(std::string_view frame) {
  SEAM_ASSIGN_OR_RETURN(const OpenpiResultFrame result, DecodeOpenpiResultFrame(frame));
  if (result.batched) return InternalError("openpi result: a batched result (actions [B, H, D]) for one observation");
  return ResponseOf(result, 0);
}

Result<std::vector<seam::v1::InferResponse>> DecodeOpenpiBatchResult(std::string_view frame, size_t rows) {
  SEAM_ASSIGN_OR_RETURN(const OpenpiResultFrame result, DecodeOpenpiResultFrame(frame));
  if (!result.batched || result.rows.size() != rows) {
    return InternalError("openpi result: expected actions [" + std::to_string(rows) + ", H, D] for a batch of " +
                         std::to_string(rows) + ", got " +
                         (result.batched ? std::to_string(result.rows.size()) + " rows" : std::string("[H, D]")));
  }
  std::vector<seam::v1::InferResponse> responses;
  responses.reserve(rows);
  for (size_t i = 0; i < rows; ++i) {
    SEAM_ASSIGN_OR_RETURN(seam::v1::InferResponse response, ResponseOf(result, i));
    responses.push_back(std::move(response));
  }
  return responses;
}

Result<OpenpiServerInfo> DecodeOpenpiMetadata(std::string_view frame) {
  SEAM_ASSIGN_OR_RETURN(const OpenpiMetadataFrame m, DecodeOpenpiMetadataFrame(frame));
  OpenpiServerInfo info;
  info.model_name = m.model_name;
  info.protocol = m.protocol;
  info.horizon = m.horizon;
  info.action_dim = m.action_dim;
  info.execute_steps = m.execute_steps;
  info.max_batch = m.max_batch;
  return info;
}

Status OpenpiErrorStatus(std::string_view text) {
  if (text.empty()) return Status(StatusCode::kUnknown, "the openpi server sent an empty error frame");
  for (int c = static_cast<int>(StatusCode::kCancelled); c <= static_cast<int>(StatusCode::kUnauthenticated); ++c) {
    const auto code = static_cast<StatusCode>(c);
    const std::string prefix = std::string(StatusCodeName(code)) + ": ";
    if (text.substr(0, prefix.size()) == prefix) return Status(code, std::string(text.substr(prefix.size())));
  }
  return Status(StatusCode::kUnknown, std::string(text));
}

OpenpiTransport::OpenpiTransport(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

OpenpiTransport::~OpenpiTransport() {
  if (!impl_ || !impl_->open) return;
  beast::get_lowest_layer(impl_->ws).expires_after(kCloseTimeout);
  impl_->ws.async_close(websocket::close_code::normal, [](beast::error_code) {});
  impl_->Run();
}

bool OpenpiTransport::connected() const { return impl_->open; }

const OpenpiServerInfo& OpenpiTransport::server_info() const { return impl_->info; }

Result<std::unique_ptr<OpenpiTransport>> OpenpiTransport::Connect(const OpenpiConnectOptions& options) {
  if (options.host.empty() || options.port < 1 || options.port > 65535) {
    return InvalidArgumentError("openpi target '" + options.host + ":" + std::to_string(options.port) +
                                "' is not HOST:PORT");
  }
  const std::string address = options.host + ":" + std::to_string(options.port);
  auto impl = std::make_unique<Impl>();
  const Clock::time_point deadline = Clock::now() + options.timeout;
  beast::tcp_stream& stream = beast::get_lowest_layer(impl->ws);
  beast::error_code ec;

  tcp::resolver resolver(impl->ioc);
  const tcp::resolver::results_type endpoints = resolver.resolve(options.host, std::to_string(options.port), ec);
  if (ec) return UnavailableError("openpi: cannot resolve " + address + ": " + ec.message());
  stream.expires_at(deadline);
  stream.async_connect(endpoints, [&ec](beast::error_code e, const tcp::endpoint&) { ec = e; });
  impl->Run();
  if (ec) return impl->TransportError(ec, "connecting to " + address);
  // Small frames (the result) must not wait behind Nagle for the peer's delayed ACK.
  stream.socket().set_option(tcp::no_delay(true), ec);

  impl->ws.set_option(websocket::stream_base::decorator([key = options.api_key](websocket::request_type& request) {
    request.set(http::field::user_agent, "seam-bench");
    if (!key.empty()) request.set(http::field::authorization, "Api-Key " + key);
  }));
  // One frame per observation, as openpi's Python client sends it.
  impl->ws.auto_fragment(false);
  impl->ws.write_buffer_bytes(kWriteBufferBytes);
  impl->ws.binary(true);

  websocket::response_type response;
  const std::string target = options.query.empty() ? "/" : "/?" + options.query;
  stream.expires_at(deadline);
  impl->ws.async_handshake(response, address, target, [&ec](beast::error_code e) { ec = e; });
  impl->Run();
  if (ec == websocket::error::upgrade_declined) return HttpRefusal(response.result_int(), response.body());
  if (ec) return impl->TransportError(ec, "the WebSocket upgrade at " + address);

  stream.expires_at(deadline);
  Status read = impl->ReadFrame("reading the metadata frame");
  stream.expires_never();
  if (!read.ok()) return read;
  SEAM_ASSIGN_OR_RETURN(impl->info, DecodeOpenpiMetadata(BufferText(impl->in)));
  impl->open = true;
  impl->closed_why.clear();
  return std::unique_ptr<OpenpiTransport>(new OpenpiTransport(std::move(impl)));
}

Result<seam::v1::InferResponse> OpenpiTransport::Infer(const seam::v1::InferRequest& request,
                                                       std::chrono::milliseconds timeout) {
  Impl& s = *impl_;
  if (!s.open) return UnavailableError("openpi: the connection is closed (" + s.closed_why + "); connect again");
  s.out.clear();
  MsgpackPacker packer(&s.out);
  SEAM_RETURN_IF_ERROR(PackObservation(request, packer));
  SEAM_ASSIGN_OR_RETURN(std::string frame, s.Exchange(timeout));
  Result<seam::v1::InferResponse> response = DecodeOpenpiResult(frame);
  if (!response.ok()) s.Drop(response.status());
  return response;
}

Result<std::vector<seam::v1::InferResponse>> OpenpiTransport::InferBatch(
    const std::vector<seam::v1::InferRequest>& requests, std::chrono::milliseconds timeout) {
  Impl& s = *impl_;
  if (!s.open) return UnavailableError("openpi: the connection is closed (" + s.closed_why + "); connect again");
  s.out.clear();
  SEAM_RETURN_IF_ERROR(PackBatch(requests, &s.out));
  SEAM_ASSIGN_OR_RETURN(std::string frame, s.Exchange(timeout));
  Result<std::vector<seam::v1::InferResponse>> responses = DecodeOpenpiBatchResult(frame, requests.size());
  if (!responses.ok()) s.Drop(responses.status());
  return responses;
}

}  // namespace seam::load
