# tools/: the developer tools that need the server's internals, apart from client/ (what a
# robot installs). seam-bench (denoise: the runtime's Euler loop in-process; service: the
# engine in-process against a SeamServer on loopback; load: virtual robots against a
# running seam-server) and seam-demo (chains of chunks sampled in-process). They may link
# anything; nothing in server/ or client/ links them.

# tool_model: loads a bundle and reports it for the in-process tools (LibTorch runtime).
add_library(seam_tool_support common/tool_model.cc)
seam_target_defaults(seam_tool_support)
target_link_libraries(seam_tool_support PUBLIC seam_runtime seam_tool_common)

add_library(seam_denoise_benchmark seam_bench/denoise_benchmark.cc)
seam_target_defaults(seam_denoise_benchmark)
target_link_libraries(seam_denoise_benchmark PUBLIC seam_runtime seam_guidance seam_tool_support)

add_library(seam_service_benchmark seam_bench/service_overhead.cc)
seam_target_defaults(seam_service_benchmark)
target_link_libraries(seam_service_benchmark PUBLIC seam_service seam_engine seam_client seam_denoise_benchmark
                      seam_tool_support)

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
  seam_add_gtest(seam_denoise_benchmark_test SOURCES seam_bench/denoise_benchmark_test.cc
                 LIBS seam_denoise_benchmark seam_test_support)
endif()

# The load tester: statistics, JSON/CSV shape and flag parsing; then end to end against an
# in-process seam-server on the tiny test bundle (the library, and the seam-bench binary).
seam_add_gtest(seam_load_test
  SOURCES seam_bench/load_report_test.cc seam_bench/load_generator_test.cc
  LIBS seam_load_support seam_client_testing)
seam_add_gtest(seam_load_end_to_end_test
  SOURCES seam_bench/load_end_to_end_test.cc
  LIBS seam_load_support seam_service seam_engine
  PROPERTIES FIXTURES_REQUIRED test_bundles TIMEOUT 300)
if(TARGET seam_load_end_to_end_test)
  add_dependencies(seam_load_end_to_end_test seam-bench)
  target_compile_definitions(seam_load_end_to_end_test PRIVATE
    SEAM_TEST_DATA_DIR="${CMAKE_BINARY_DIR}/test_data"
    SEAM_BENCH_PATH="$<TARGET_FILE:seam-bench>")
endif()
# scripts/load_report.py on a small hand-written JSON: a table row per level, the PNG written.
if(SEAM_BUILD_TESTS)
  seam_add_pytest(seam_load_report_python_test FILES ${CMAKE_CURRENT_SOURCE_DIR}/seam_bench/test_load_report.py
                  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/seam_bench)
endif()
