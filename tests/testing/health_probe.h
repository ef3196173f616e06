// Test helper: asks a server's grpc.health.v1 service for the whole server's status, by
// generic stub (the tests link no health proto).
// Returns "SERVING", "NOT_SERVING", "UNKNOWN" (an unexpected reply) or "ERROR <message>".
// Blocks up to five seconds. Thread-safety: stateless.
#pragma once

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

namespace seam::testing {

inline std::string HealthStatus(const std::shared_ptr<grpc::Channel>& channel) {
  grpc::ClientContext context;
  // grpc.health.v1.HealthCheckRequest{service: ""} serializes to zero bytes.
  grpc::Slice empty(std::string{});
  grpc::ByteBuffer request_buffer(&empty, 1), response_buffer;
  grpc::GenericStub generic(channel);
  grpc::Status status;
  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  generic.UnaryCall(&context, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request_buffer, &response_buffer,
                    [&](grpc::Status s) {
                      std::lock_guard<std::mutex> lock(mu);
                      status = s;
                      done = true;
                      cv.notify_one();
                    });
  std::unique_lock<std::mutex> lock(mu);
  cv.wait(lock, [&] { return done; });
  if (!status.ok()) return "ERROR " + status.error_message();
  std::vector<grpc::Slice> slices;
  response_buffer.Dump(&slices);
  std::string bytes;
  for (auto& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  // HealthCheckResponse{status = 1 (SERVING) | 2 (NOT_SERVING)}: field 1 varint.
  if (bytes.size() == 2 && bytes[0] == 0x08) return bytes[1] == 1 ? "SERVING" : "NOT_SERVING";
  return "UNKNOWN";
}

}  // namespace seam::testing
