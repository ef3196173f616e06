# The gRPC front end: validation, the policy service, the server assembly, seam-server.
# The only library that sees gRPC; it hands plain C++ requests to the engine.
add_library(seam_service
  access_control.cc
  policy_service.cc
  request_validator.cc
  seam_server.cc
  torch_policy_engine.cc)
seam_target_defaults(seam_service)
target_link_libraries(seam_service PUBLIC
  seam_proto seam_grpc_status seam_runtime seam_guidance seam_preprocess seam_scheduler seam_sessions
  seam_server_metrics gRPC::grpc++ gRPC::grpc++_reflection spdlog::spdlog)

add_executable(seam-server main.cc)
seam_target_defaults(seam-server)
target_link_libraries(seam-server PRIVATE seam_service CLI11::CLI11 spdlog::spdlog)

seam_add_gtest(seam_request_validator_test SOURCES request_validator_test.cc LIBS seam_service)
