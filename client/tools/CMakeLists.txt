# The tools a robot installs with the client: seam-cli and seam-eval, on the client library
# (and, for seam-eval, the simulator). Nothing here links server code; the tools that need
# the server's internals (seam-bench, seam-demo) are in the top-level tools/.
# seam_tool_common (progress line, machine description) has no LibTorch and no gRPC; tools/
# uses it too.
add_library(seam_tool_common common/progress.cc common/machine_info.cc)
seam_target_defaults(seam_tool_common)

# seam-cli: the networked tool on the client library (metadata, health, one Infer call).
add_library(seam_cli_support seam_cli/cli_json.cc)
seam_target_defaults(seam_cli_support)
target_link_libraries(seam_cli_support PUBLIC seam_client seam_proto nlohmann_json::nlohmann_json)

add_executable(seam-cli seam_cli/main.cc)
seam_target_defaults(seam-cli)
target_link_libraries(seam-cli PRIVATE seam_cli_support seam_client CLI11::CLI11)

if(SEAM_BUILD_TESTS)
  seam_add_gtest(seam_cli_test SOURCES seam_cli/cli_json_test.cc seam_cli/cli_end_to_end_test.cc
                 LIBS seam_cli_support seam_client_testing PROPERTIES TIMEOUT 120)
  # The end-to-end tests run the seam-cli binary against an in-process fake server.
  add_dependencies(seam_cli_test seam-cli)
  target_compile_definitions(seam_cli_test PRIVATE SEAM_CLI_PATH="$<TARGET_FILE:seam-cli>")
endif()

# seam-eval: closed-loop evaluation on the bifurcation suite through seam-server.
add_subdirectory(seam_eval)
