# seam-cli: what a robot's operator installs with the client library (metadata, health, one
# Infer call). Nothing here links server code or the lab in tools/.
add_library(seam_cli_support cli_json.cc)
seam_target_defaults(seam_cli_support)
target_link_libraries(seam_cli_support PUBLIC seam_client seam_proto seam_guidance_methods nlohmann_json::nlohmann_json)

add_executable(seam-cli main.cc)
seam_target_defaults(seam-cli)
target_link_libraries(seam-cli PRIVATE seam_cli_support seam_client CLI11::CLI11)

if(SEAM_BUILD_TESTS)
  seam_add_gtest(seam_cli_test SOURCES cli_json_test.cc cli_end_to_end_test.cc
                 LIBS seam_cli_support seam_client_testing PROPERTIES TIMEOUT 120)
  # The end-to-end tests run the seam-cli binary against an in-process fake server.
  add_dependencies(seam_cli_test seam-cli)
  target_compile_definitions(seam_cli_test PRIVATE SEAM_CLI_PATH="$<TARGET_FILE:seam-cli>")
endif()
