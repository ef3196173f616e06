// FakePolicyServer: an in-process seam.v1.PolicyService for client tests, on 127.0.0.1 with
// a port the kernel picks, and gRPC's default health service.
//
// Contract
// - GetMetadata records each request and returns metadata() (default: H = 6, D = 8, 2 real
//   dims, K = 2), whatever model the request names.
// - Infer records each request, then runs the handler. The default handler answers a
//   chunk with chunk_id = 1, 2, 3, ... and actions[h][d] = FakeAction(chunk_id, h, d) of
//   shape [H, real dims], echoing the seed, the request id and the inference delay (in
//   GuidanceReport). A test replaces the handler to fail, sleep, inspect or answer its own
//   chunks.
// - StartSession answers the requested id, or "session-N"; EndSession records the id.
// - SetServing flips the health status of every service (including "").
// Thread-safety: the recorders and setters are safe from any thread (handlers run on
// gRPC's threads).
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <grpcpp/server.h>

#include "seam/v1/policy.grpc.pb.h"

namespace seam::testing {

// The default handler's action value: easy to check by eye and unique per cell.
float FakeAction(uint64_t chunk_id, int row, int dim);

class FakePolicyService final : public seam::v1::PolicyService::Service {
 public:
  using InferHandler =
      std::function<grpc::Status(grpc::ServerContext*, const seam::v1::InferRequest&, seam::v1::InferResponse*)>;

  FakePolicyService();

  void set_metadata(const seam::v1::ModelMetadata& metadata);
  seam::v1::ModelMetadata metadata() const;
  void set_infer_handler(InferHandler handler);
  // The default handler, for a custom one that wraps it.
  grpc::Status DefaultInfer(const seam::v1::InferRequest& request, seam::v1::InferResponse* response);

  std::vector<seam::v1::InferRequest> infer_requests() const;
  std::vector<seam::v1::GetMetadataRequest> metadata_requests() const;
  int infer_calls() const { return infer_calls_.load(); }
  int metadata_calls() const { return metadata_calls_.load(); }
  int start_session_calls() const { return start_session_calls_.load(); }
  std::vector<std::string> ended_sessions() const;

  grpc::Status GetMetadata(grpc::ServerContext* context, const seam::v1::GetMetadataRequest*,
                           seam::v1::ModelMetadata* response) override;
  grpc::Status Infer(grpc::ServerContext* context, const seam::v1::InferRequest* request,
                     seam::v1::InferResponse* response) override;
  grpc::Status StartSession(grpc::ServerContext* context, const seam::v1::StartSessionRequest* request,
                            seam::v1::StartSessionResponse* response) override;
  grpc::Status EndSession(grpc::ServerContext* context, const seam::v1::EndSessionRequest* request,
                          seam::v1::EndSessionResponse* response) override;

 private:
  mutable std::mutex mutex_;
  seam::v1::ModelMetadata metadata_;                             // guarded by mutex_
  InferHandler handler_;                                         // guarded by mutex_
  std::vector<seam::v1::InferRequest> requests_;                 // guarded by mutex_
  std::vector<seam::v1::GetMetadataRequest> metadata_requests_;  // guarded by mutex_
  std::vector<std::string> ended_;                               // guarded by mutex_
  uint64_t next_chunk_id_ = 1;                                   // guarded by mutex_
  int next_session_ = 1;                                         // guarded by mutex_
  std::atomic<int> infer_calls_{0};
  std::atomic<int> metadata_calls_{0};
  std::atomic<int> start_session_calls_{0};
};

class FakePolicyServer {
 public:
  // Starts serving (health SERVING); nullptr if the port could not be bound.
  static std::unique_ptr<FakePolicyServer> Start();
  ~FakePolicyServer();

  // "127.0.0.1:PORT".
  const std::string& address() const { return address_; }
  int port() const { return port_; }
  FakePolicyService& service() { return service_; }
  void SetServing(bool serving);

 private:
  FakePolicyServer() = default;

  FakePolicyService service_;
  std::unique_ptr<grpc::Server> server_;
  std::string address_;
  int port_ = 0;
};

}  // namespace seam::testing
