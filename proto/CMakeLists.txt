# Generated protobuf + gRPC code for seam.v1, as its own library (seam_proto). The service
# and the client link it; nothing else sees generated types.
find_program(SEAM_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
# policy.proto is the inference contract; model_control.proto the operator's control service.
set(_protos ${CMAKE_CURRENT_SOURCE_DIR}/seam/v1/policy.proto ${CMAKE_CURRENT_SOURCE_DIR}/seam/v1/model_control.proto)
set(_out ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(_generated)
foreach(_name policy model_control)
  list(APPEND _generated ${_out}/seam/v1/${_name}.pb.cc ${_out}/seam/v1/${_name}.pb.h
       ${_out}/seam/v1/${_name}.grpc.pb.cc ${_out}/seam/v1/${_name}.grpc.pb.h)
endforeach()
add_custom_command(
  OUTPUT ${_generated}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_out}
  COMMAND protobuf::protoc
          --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
          --cpp_out=${_out} --grpc_out=${_out}
          --plugin=protoc-gen-grpc=${SEAM_GRPC_CPP_PLUGIN}
          ${_protos}
  DEPENDS ${_protos}
  COMMENT "Generating seam.v1 protobuf and gRPC code")
add_library(seam_proto ${_generated})
# Generated code is not held to the project's warning flags.
target_include_directories(seam_proto SYSTEM PUBLIC $<BUILD_INTERFACE:${_out}>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/seam>)
target_link_libraries(seam_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

# seam::Status <-> grpc::Status, shared by the service and the client library.
add_library(seam_grpc_status grpc_status.cc)
seam_target_defaults(seam_grpc_status)
target_link_libraries(seam_grpc_status PUBLIC seam_common gRPC::grpc++)
seam_add_gtest(seam_grpc_status_test SOURCES grpc_status_test.cc LIBS seam_grpc_status)

# The one table of guidance methods (names, wire values, costs) that everything parsing or
# printing a method uses.
add_library(seam_guidance_methods guidance_methods.cc)
seam_target_defaults(seam_guidance_methods)
target_link_libraries(seam_guidance_methods PUBLIC seam_proto)
seam_add_gtest(seam_guidance_methods_test SOURCES guidance_methods_test.cc LIBS seam_guidance_methods)
