#include "tools/seam_bench/openpi_transport.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <msgpack.hpp>

#include <cmath>
#include <cstdint>
#include <set>
#include <utility>
#include <vector>

#include "client/client_lib/tensor_codec.h"
#include "proto/guidance_methods.h"

namespace seam::load {
namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = boost::beast::http;
namespace websocket = boost::beast::websocket;
using tcp = boost::asio::ip::tcp;
using Packer = msgpack::packer<msgpack::sbuffer>;
using Clock = std::chrono::steady_clock;

// Beast masks a client's frames through a buffer of this size, one write per buffer: the
// default 4 KiB would take ~110 writes for three 224x224 images, 64 KiB takes 7.
constexpr size_t kWriteBufferBytes = 64 * 1024;
// How long the destructor waits for the server to answer the close handshake.
constexpr std::chrono::milliseconds kCloseTimeout{1000};

// ---------------------------------------------------------------------------------------
// msgpack writing

void PackStr(Packer& p, std::string_view s) {
  p.pack_str(static_cast<uint32_t>(s.size()));
  p.pack_str_body(s.data(), static_cast<uint32_t>(s.size()));
}

// openpi's unpacker looks the array map's keys up as bytes (b"__ndarray__"): text keys would
// not be recognised, so they go as msgpack BIN.
void PackBinKey(Packer& p, std::string_view s) {
  p.pack_bin(static_cast<uint32_t>(s.size()));
  p.pack_bin_body(s.data(), static_cast<uint32_t>(s.size()));
}

void PackNdarray(Packer& p, const seam::v1::Tensor& tensor, std::string_view dtype) {
  p.pack_map(4);
  PackBinKey(p, "__ndarray__");
  p.pack_true();
  PackBinKey(p, "data");
  p.pack_bin(static_cast<uint32_t>(tensor.data().size()));
  p.pack_bin_body(tensor.data().data(), static_cast<uint32_t>(tensor.data().size()));
  PackBinKey(p, "dtype");
  PackStr(p, dtype);
  PackBinKey(p, "shape");
  p.pack_array(static_cast<uint32_t>(tensor.shape_size()));
  for (int64_t d : tensor.shape()) p.pack_int64(d);
}

// NumPy's dtype string of a proto dtype; nullptr for none.
const char* NumpyDtype(seam::v1::DataType dtype) {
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

Status PackObservation(const seam::v1::InferRequest& r, msgpack::sbuffer* out) {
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
    state_dtype = NumpyDtype(obs.state().dtype());
  }
  const bool has_method = r.guidance().method() != seam::v1::GUIDANCE_METHOD_UNSPECIFIED;
  const bool has_seed = r.noise_case() == seam::v1::InferRequest::kSeed;

  Packer p(out);
  p.pack_map(static_cast<uint32_t>(obs.images_size() + (state_dtype != nullptr) + 1 + has_method + has_seed));
  for (const seam::v1::CameraImage& image : obs.images()) {
    PackStr(p, "observation/" + image.camera());
    PackNdarray(p, image.pixels(), "|u1");
  }
  if (state_dtype != nullptr) {
    PackStr(p, "observation/state");
    PackNdarray(p, obs.state(), state_dtype);
  }
  PackStr(p, "prompt");
  PackStr(p, obs.prompt());
  if (has_method) {
    PackStr(p, "seam/method");
    PackStr(p, MethodName(r.guidance().method()));
  }
  if (has_seed) {
    PackStr(p, "seam/seed");
    p.pack_uint64(r.seed());
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------
// msgpack reading (no convert(): nothing here throws on a type mismatch)

Status Unpack(std::string_view frame, msgpack::object_handle* handle, std::string_view what) {
  try {
    *handle = msgpack::unpack(frame.data(), frame.size());
  } catch (const std::exception& e) {
    return InternalError(std::string(what) + ": not msgpack (" + e.what() + ")");
  }
  if (handle->get().type != msgpack::type::MAP) return InternalError(std::string(what) + ": not a msgpack map");
  return Status::Ok();
}

bool Bytes(const msgpack::object& o, std::string_view* out) {
  if (o.type == msgpack::type::STR) {
    *out = std::string_view(o.via.str.ptr, o.via.str.size);
    return true;
  }
  if (o.type == msgpack::type::BIN) {
    *out = std::string_view(o.via.bin.ptr, o.via.bin.size);
    return true;
  }
  return false;
}

// The value under `key` (a STR or BIN key) of a map; nullptr when there is none.
const msgpack::object* Find(const msgpack::object& map, std::string_view key) {
  if (map.type != msgpack::type::MAP) return nullptr;
  for (uint32_t i = 0; i < map.via.map.size; ++i) {
    std::string_view k;
    if (Bytes(map.via.map.ptr[i].key, &k) && k == key) return &map.via.map.ptr[i].val;
  }
  return nullptr;
}

bool Number(const msgpack::object& o, double* out) {
  switch (o.type) {
    case msgpack::type::POSITIVE_INTEGER: *out = static_cast<double>(o.via.u64); return true;
    case msgpack::type::NEGATIVE_INTEGER: *out = static_cast<double>(o.via.i64); return true;
    case msgpack::type::FLOAT32:
    case msgpack::type::FLOAT64: *out = o.via.f64; return true;
    default: return false;
  }
}

bool Integer(const msgpack::object& o, int64_t* out) {
  if (o.type == msgpack::type::POSITIVE_INTEGER && o.via.u64 <= static_cast<uint64_t>(INT64_MAX)) {
    *out = static_cast<int64_t>(o.via.u64);
    return true;
  }
  if (o.type == msgpack::type::NEGATIVE_INTEGER) {
    *out = o.via.i64;
    return true;
  }
  return false;
}

// Optional fields: absent (or nil) leaves *out alone; present with the wrong type is an error.
Status OptionalText(const msgpack::object& map, std::string_view key, std::string* out, std::string_view what) {
  const msgpack::object* v = Find(map, key);
  if (v == nullptr || v->type == msgpack::type::NIL) return Status::Ok();
  std::string_view text;
  if (!Bytes(*v, &text)) return InternalError(std::string(what) + " \"" + std::string(key) + "\": not a string");
  out->assign(text);
  return Status::Ok();
}

template <typename T>
Status OptionalInteger(const msgpack::object& map, std::string_view key, T* out, std::string_view what) {
  const msgpack::object* v = Find(map, key);
  if (v == nullptr || v->type == msgpack::type::NIL) return Status::Ok();
  int64_t value = 0;
  if (!Integer(*v, &value)) return InternalError(std::string(what) + " \"" + std::string(key) + "\": not an integer");
  *out = static_cast<T>(value);
  return Status::Ok();
}

Status OptionalNumber(const msgpack::object& map, std::string_view key, double* out, std::string_view what) {
  const msgpack::object* v = Find(map, key);
  if (v == nullptr || v->type == msgpack::type::NIL) return Status::Ok();
  if (!Number(*v, out)) return InternalError(std::string(what) + " \"" + std::string(key) + "\": not a number");
  return Status::Ok();
}

// The actions array: openpi's ndarray map, float32, 2-D, data of exactly H·D·4 bytes.
Status ReadActions(const msgpack::object& o, seam::v1::Tensor* out) {
  const std::string what = "openpi result \"actions\"";
  const msgpack::object* marker = Find(o, "__ndarray__");
  if (marker == nullptr || marker->type != msgpack::type::BOOLEAN || !marker->via.boolean) {
    return InternalError(what + ": not an ndarray map (no __ndarray__: true)");
  }
  std::string_view dtype, data;
  const msgpack::object* dtype_obj = Find(o, "dtype");
  const msgpack::object* data_obj = Find(o, "data");
  const msgpack::object* shape_obj = Find(o, "shape");
  if (dtype_obj == nullptr || !Bytes(*dtype_obj, &dtype)) return InternalError(what + ": no dtype string");
  if (dtype != "<f4") return InternalError(what + ": dtype " + std::string(dtype) + ", expected <f4");
  if (data_obj == nullptr || !Bytes(*data_obj, &data)) return InternalError(what + ": no data bytes");
  if (shape_obj == nullptr || shape_obj->type != msgpack::type::ARRAY || shape_obj->via.array.size != 2) {
    return InternalError(what + ": shape is not [H, D]");
  }
  out->Clear();
  out->set_dtype(seam::v1::DATA_TYPE_FLOAT32);
  uint64_t elements = 1;
  for (uint32_t i = 0; i < 2; ++i) {
    int64_t d = 0;
    if (!Integer(shape_obj->via.array.ptr[i], &d) || d < 0 || d > (int64_t{1} << 24)) {
      return InternalError(what + ": shape is not [H, D] of non-negative integers");
    }
    out->add_shape(d);
    elements *= static_cast<uint64_t>(d);
  }
  if (data.size() != elements * sizeof(float)) {
    return InternalError(what + ": " + std::to_string(data.size()) + " data bytes for " + std::to_string(elements) +
                         " float32 values");
  }
  out->set_data(data.data(), data.size());
  return Status::Ok();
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
  SEAM_RETURN_IF_ERROR(PackObservation(request, &buffer));
  return std::string(buffer.data(), buffer.size());
}

Result<seam::v1::InferResponse> DecodeOpenpiResult(std::string_view frame) {
  constexpr std::string_view kWhat = "openpi result";
  msgpack::object_handle handle;
  SEAM_RETURN_IF_ERROR(Unpack(frame, &handle, kWhat));
  const msgpack::object& root = handle.get();
  seam::v1::InferResponse response;
  const msgpack::object* actions = Find(root, "actions");
  if (actions == nullptr) return InternalError("openpi result: no \"actions\"");
  SEAM_RETURN_IF_ERROR(ReadActions(*actions, response.mutable_actions()));
  uint64_t chunk_id = 0;
  SEAM_RETURN_IF_ERROR(OptionalInteger(root, "chunk_id", &chunk_id, kWhat));
  response.set_chunk_id(chunk_id);
  if (const msgpack::object* timing = Find(root, "server_timing"); timing != nullptr) {
    double infer_ms = 0;
    SEAM_RETURN_IF_ERROR(OptionalNumber(*timing, "infer_ms", &infer_ms, "openpi result server_timing"));
    if (!std::isfinite(infer_ms) || infer_ms < 0) return InternalError("openpi result: infer_ms is not a duration");
    response.mutable_timing()->set_total_us(std::llround(infer_ms * 1000.0));
  }
  if (const msgpack::object* seam = Find(root, "seam"); seam != nullptr) {
    constexpr std::string_view kSeam = "openpi result seam";
    std::string requested, applied, skipped;
    double lambda = 0;
    int32_t window = 0;
    SEAM_RETURN_IF_ERROR(OptionalText(*seam, "requested", &requested, kSeam));
    SEAM_RETURN_IF_ERROR(OptionalText(*seam, "applied", &applied, kSeam));
    SEAM_RETURN_IF_ERROR(OptionalText(*seam, "skipped_reason", &skipped, kSeam));
    SEAM_RETURN_IF_ERROR(OptionalNumber(*seam, "lambda", &lambda, kSeam));
    SEAM_RETURN_IF_ERROR(OptionalInteger(*seam, "window", &window, kSeam));
    seam::v1::GuidanceReport* g = response.mutable_guidance();
    g->set_requested(MethodFromName(requested));
    g->set_applied(MethodFromName(applied));
    g->set_skipped_reason(skipped);
    g->set_lambda(lambda);
    g->set_window(window);
  }
  return response;
}

Result<OpenpiServerInfo> DecodeOpenpiMetadata(std::string_view frame) {
  constexpr std::string_view kWhat = "openpi metadata";
  msgpack::object_handle handle;
  SEAM_RETURN_IF_ERROR(Unpack(frame, &handle, kWhat));
  const msgpack::object& root = handle.get();
  OpenpiServerInfo info;
  SEAM_RETURN_IF_ERROR(OptionalText(root, "model_name", &info.model_name, kWhat));
  SEAM_RETURN_IF_ERROR(OptionalText(root, "protocol", &info.protocol, kWhat));
  SEAM_RETURN_IF_ERROR(OptionalInteger(root, "horizon", &info.horizon, kWhat));
  SEAM_RETURN_IF_ERROR(OptionalInteger(root, "action_dim", &info.action_dim, kWhat));
  SEAM_RETURN_IF_ERROR(OptionalInteger(root, "execute_steps", &info.execute_steps, kWhat));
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
  SEAM_RETURN_IF_ERROR(PackObservation(request, &s.out));

  beast::tcp_stream& stream = beast::get_lowest_layer(s.ws);
  // One deadline for the send and the answer: the read and write timers share it.
  stream.expires_after(timeout);
  beast::error_code ec;
  s.ws.async_write(net::buffer(s.out.data(), s.out.size()), [&ec](beast::error_code e, size_t) { ec = e; });
  s.Run();
  Status status = ec ? s.TransportError(ec, "sending the observation") : s.ReadFrame("waiting for the result");
  stream.expires_never();
  if (!status.ok()) {
    s.Drop(status);
    return status;
  }
  Result<seam::v1::InferResponse> response = DecodeOpenpiResult(BufferText(s.in));
  if (!response.ok()) s.Drop(response.status());
  return response;
}

}  // namespace seam::load
