# The gRPC client library (seam_client): tensor codec, PolicyClient (deadlines, retries on
# UNAVAILABLE, round-robin with client-side health checking) and ChunkExecutor (the robot
# loop helper). No LibTorch here.

# grpc.health.v1 stubs: Debian's grpc++ ships neither health.proto nor generated code, so
# the client generates them from its own copy (proto/grpc/health/v1/health.proto).
find_program(SEAM_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
set(_health_proto_dir ${CMAKE_CURRENT_SOURCE_DIR}/proto)
set(_health_proto ${_health_proto_dir}/grpc/health/v1/health.proto)
set(_health_out ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(_health_generated
    ${_health_out}/grpc/health/v1/health.pb.cc ${_health_out}/grpc/health/v1/health.pb.h
    ${_health_out}/grpc/health/v1/health.grpc.pb.cc ${_health_out}/grpc/health/v1/health.grpc.pb.h)
add_custom_command(
  OUTPUT ${_health_generated}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_health_out}
  COMMAND protobuf::protoc
          --proto_path=${_health_proto_dir}
          --cpp_out=${_health_out} --grpc_out=${_health_out}
          --plugin=protoc-gen-grpc=${SEAM_GRPC_CPP_PLUGIN}
          ${_health_proto}
  DEPENDS ${_health_proto}
  COMMENT "Generating grpc.health.v1 protobuf and gRPC code")
add_library(seam_health_proto ${_health_generated})
target_include_directories(seam_health_proto SYSTEM PUBLIC $<BUILD_INTERFACE:${_health_out}>)
target_link_libraries(seam_health_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

add_library(seam_client
  channel_config.cc
  model_selector.cc
  retry_policy.cc
  tensor_codec.cc
  policy_client.cc
  chunk_executor.cc
  default_observation.cc)
seam_target_defaults(seam_client)
target_link_libraries(seam_client PUBLIC seam_common seam_proto seam_grpc_status gRPC::grpc++
                      PRIVATE seam_health_proto Threads::Threads)

if(SEAM_BUILD_TESTS)
  # An in-process fake PolicyService on 127.0.0.1 with the default health service.
  add_library(seam_client_testing testing/fake_policy_server.cc)
  seam_target_defaults(seam_client_testing)
  target_link_libraries(seam_client_testing PUBLIC seam_client seam_proto gRPC::grpc++)

  seam_add_gtest(seam_client_test
    SOURCES channel_config_test.cc retry_policy_test.cc tensor_codec_test.cc policy_client_test.cc
            chunk_executor_test.cc default_observation_test.cc
    LIBS seam_client seam_client_testing
    PROPERTIES TIMEOUT 120)
endif()

# Installed as a CMake package, so a robot stack links the client with
#   find_package(seam_client REQUIRED)  ...  target_link_libraries(app seam::seam_client)
# (tests/package builds such a consumer against a staged install).
include(CMakePackageConfigHelpers)
install(TARGETS seam_client seam_proto seam_grpc_status seam_common seam_health_proto
        EXPORT seam_clientTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES channel_config.h chunk_executor.h default_observation.h model_selector.h policy_client.h retry_policy.h tensor_codec.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/seam/client/client_lib)
install(FILES ${PROJECT_SOURCE_DIR}/common/status.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/seam/common)
install(FILES ${PROJECT_SOURCE_DIR}/proto/grpc_status.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/seam/proto)
install(FILES ${PROJECT_BINARY_DIR}/proto/generated/seam/v1/policy.pb.h
              ${PROJECT_BINARY_DIR}/proto/generated/seam/v1/policy.grpc.pb.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/seam/seam/v1)
install(EXPORT seam_clientTargets NAMESPACE seam::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/seam_client)
configure_package_config_file(seam_clientConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/seam_clientConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/seam_client)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/seam_clientConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/seam_clientConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/seam_clientConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/seam_client)
