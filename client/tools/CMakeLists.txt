# Tools built on the libraries. The in-process ones (denoise benchmark, local demo) link
# the runtime directly; the networked ones arrive with the client library.
# seam_tool_common has no LibTorch, for the networked tools (seam-eval).
add_library(seam_tool_common common/progress.cc common/machine_info.cc)
seam_target_defaults(seam_tool_common)

add_library(seam_tool_support common/tool_model.cc)
seam_target_defaults(seam_tool_support)
target_link_libraries(seam_tool_support PUBLIC seam_runtime seam_tool_common)

add_library(seam_denoise_benchmark seam_bench/denoise_benchmark.cc)
seam_target_defaults(seam_denoise_benchmark)
target_link_libraries(seam_denoise_benchmark PUBLIC seam_runtime seam_guidance seam_tool_support)

add_library(seam_service_benchmark seam_bench/service_overhead.cc)
seam_target_defaults(seam_service_benchmark)
target_link_libraries(seam_service_benchmark PUBLIC seam_service seam_client seam_denoise_benchmark seam_tool_support)

# seam-bench load: virtual robots against a running seam-server, on the client library
# only (no LibTorch, no server code).
add_library(seam_load_support
  seam_bench/load_generator.cc
  seam_bench/load_report.cc
  seam_bench/load_command.cc)
seam_target_defaults(seam_load_support)
target_link_libraries(seam_load_support PUBLIC seam_client seam_tool_common CLI11::CLI11
                      nlohmann_json::nlohmann_json Threads::Threads)

add_executable(seam-bench seam_bench/main.cc)
seam_target_defaults(seam-bench)
target_link_libraries(seam-bench PRIVATE seam_denoise_benchmark seam_service_benchmark
                      seam_load_support CLI11::CLI11 nlohmann_json::nlohmann_json spdlog::spdlog)

add_executable(seam-demo seam_demo/main.cc)
seam_target_defaults(seam-demo)
target_link_libraries(seam-demo PRIVATE seam_runtime seam_metrics seam_tool_support CLI11::CLI11
                      spdlog::spdlog)

if(SEAM_BUILD_TESTS)
  add_executable(seam_denoise_benchmark_test seam_bench/denoise_benchmark_test.cc)
  seam_target_defaults(seam_denoise_benchmark_test)
  target_link_libraries(seam_denoise_benchmark_test PRIVATE seam_denoise_benchmark
                        seam_test_support GTest::gtest_main)
  gtest_discover_tests(seam_denoise_benchmark_test)
endif()

# The load tester: statistics, JSON/CSV shape and flag parsing; then end to end against an
# in-process seam-server on the tiny test bundle (the library, and the seam-bench binary).
seam_add_gtest(seam_load_test
  SOURCES seam_bench/load_report_test.cc seam_bench/load_generator_test.cc
  LIBS seam_load_support seam_client_testing)
seam_add_gtest(seam_load_end_to_end_test
  SOURCES seam_bench/load_end_to_end_test.cc
  LIBS seam_load_support seam_service
  PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 300)
if(TARGET seam_load_end_to_end_test)
  add_dependencies(seam_load_end_to_end_test seam-bench)
  target_compile_definitions(seam_load_end_to_end_test PRIVATE
    SEAM_TEST_DATA_DIR="${CMAKE_BINARY_DIR}/test_data"
    SEAM_BENCH_PATH="$<TARGET_FILE:seam-bench>")
endif()
# scripts/load_report.py on a small hand-written JSON: a table row per level, the PNG written.
if(SEAM_BUILD_TESTS)
  add_test(NAME seam_load_report_python_test
           COMMAND ${SEAM_PYTHON} -m pytest -q -p no:cacheprovider
                   ${CMAKE_CURRENT_SOURCE_DIR}/seam_bench/test_load_report.py
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/seam_bench)
  set_tests_properties(seam_load_report_python_test PROPERTIES TIMEOUT 300)
endif()

# seam-cli: the networked tool on the client library (metadata, health, one Infer call).
add_library(seam_cli_support seam_cli/cli_json.cc)
seam_target_defaults(seam_cli_support)
target_link_libraries(seam_cli_support PUBLIC seam_client seam_proto nlohmann_json::nlohmann_json)

add_executable(seam-cli seam_cli/main.cc)
seam_target_defaults(seam-cli)
target_link_libraries(seam-cli PRIVATE seam_cli_support seam_client CLI11::CLI11)

if(SEAM_BUILD_TESTS)
  add_executable(seam_cli_test seam_cli/cli_json_test.cc seam_cli/cli_end_to_end_test.cc)
  seam_target_defaults(seam_cli_test)
  target_link_libraries(seam_cli_test PRIVATE seam_cli_support seam_client_testing
                        GTest::gtest_main)
  # The end-to-end tests run the seam-cli binary against an in-process fake server.
  add_dependencies(seam_cli_test seam-cli)
  target_compile_definitions(seam_cli_test PRIVATE SEAM_CLI_PATH="$<TARGET_FILE:seam-cli>")
  gtest_discover_tests(seam_cli_test PROPERTIES TIMEOUT 120)
endif()

# seam-eval: closed-loop evaluation on the bifurcation suite through seam-server.
add_subdirectory(seam_eval)
