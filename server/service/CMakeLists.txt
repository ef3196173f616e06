# The gRPC front end: validation, the policy service, the server assembly, seam-server.
# The only server library that sees gRPC; it hands plain C++ requests to a PolicyEngine and
# links no LibTorch: the engine (server/engine, seam_engine) is handed in by whoever starts
# the server (seam-server's main.cc, the tools, the tests).

# The engine boundary: InferenceRequest and PolicyEngine, torch-free and gRPC-free. The
# service calls through it; seam_engine implements it.
add_library(seam_engine_api INTERFACE)
target_include_directories(seam_engine_api INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(seam_engine_api INTERFACE seam_common seam_manifest seam_guidance seam_preprocess)

# The policy service: request parsing and validation, access control, the gRPC methods
# and their in-process twin (PolicyService::SubmitInfer) for the other front ends.
add_library(seam_policy_service
  access_control.cc
  policy_service.cc
  request_parsing.cc
  request_validator.cc)
seam_target_defaults(seam_policy_service)
target_link_libraries(seam_policy_service PUBLIC
  seam_engine_api seam_proto seam_guidance_methods seam_grpc_status seam_guidance seam_preprocess seam_scheduler seam_sessions
  seam_server_metrics seam_model_manager gRPC::grpc++ gRPC::grpc++_reflection spdlog::spdlog)

# The server assembly: gRPC, the openpi WebSocket endpoint (server/openpi) and /metrics
# around one PolicyService.
add_library(seam_service seam_server.cc model_control_service.cc)
seam_target_defaults(seam_service)
target_link_libraries(seam_service PUBLIC seam_policy_service seam_openpi)

# The composition root: the service with the LibTorch engine.
add_executable(seam-server main.cc)
seam_target_defaults(seam-server)
target_link_libraries(seam-server PRIVATE seam_service seam_engine CLI11::CLI11 spdlog::spdlog)

seam_add_gtest(seam_request_validator_test SOURCES request_validator_test.cc request_parsing_test.cc LIBS seam_policy_service)
