# tools/: the lab, apart from the product (server/, client/): the bifurcation simulator and
# its demonstrations (sim/), the smoothness metrics (metrics/), the closed-loop evaluator
# seam-eval (seam_eval/), seam-bench (denoise: the runtime's Euler loop in-process; service:
# the engine in-process against a SeamServer on loopback; load: virtual robots against a
# running seam-server), seam-demo (chains of chunks sampled in-process), and every measured
# result (results/). They may link anything; nothing in server/ or client/ links them
# (scripts/check_layering.py).

# seam_tool_common (progress line, machine description): no LibTorch and no gRPC.
add_library(seam_tool_common common/progress.cc common/machine_info.cc)
seam_target_defaults(seam_tool_common)

add_subdirectory(sim)
add_subdirectory(metrics)
add_subdirectory(seam_eval)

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
# (no LibTorch, no server internals). Its openpi transport speaks the WebSocket protocol on
# Boost.Beast (header-only in Boost 1.74), with the server's own openpi wire library
# (seam_openpi_wire: msgpack-c++ only), so client and server share one codec.
find_package(Boost 1.74 REQUIRED)
if(NOT TARGET msgpackc-cxx)
  find_package(msgpack 4.1 CONFIG REQUIRED GLOBAL)
endif()
add_library(seam_load_support
  seam_bench/load_generator.cc
  seam_bench/load_report.cc
  seam_bench/load_command.cc
  seam_bench/openpi_transport.cc)
seam_target_defaults(seam_load_support)
target_link_libraries(seam_load_support PUBLIC seam_client seam_tool_common CLI11::CLI11
                      nlohmann_json::nlohmann_json Threads::Threads seam_openpi_wire
                      PRIVATE Boost::headers)
# PUBLIC, and the same as server/openpi's: the end-to-end test links the server's openpi
# code too, and Beast's and msgpack's templates are laid out by these macros, so a binary
# whose translation units disagree breaks the one-definition rule (a Beast HTTP parser built
# with the other string_view crashes).
target_compile_definitions(seam_load_support PUBLIC MSGPACK_NO_BOOST BOOST_BEAST_USE_STD_STRING_VIEW)
# As for server/openpi/openpi_server.cc: GCC 12 at -O3 reports -Wnull-dereference inside
# Boost.Asio's scheduler once it is inlined into our handlers; the warning is Asio's.
set_source_files_properties(seam_bench/openpi_transport.cc seam_bench/openpi_transport_test.cc
                            PROPERTIES COMPILE_OPTIONS "-Wno-null-dereference")

# --mix names and the openpi transport's method names come from the one method table.
target_link_libraries(seam_load_support PUBLIC seam_guidance_methods)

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
# in-process seam-server on the tiny test bundle (the library, and the seam-bench binary),
# over gRPC and over the server's openpi endpoint.
seam_add_gtest(seam_load_test
  SOURCES seam_bench/load_report_test.cc seam_bench/load_generator_test.cc
  LIBS seam_load_support seam_client_testing)
# The openpi transport's conversions, checked against the server's own openpi decoder and
# encoder (no server runs).
seam_add_gtest(seam_openpi_transport_test
  SOURCES seam_bench/openpi_transport_test.cc
  LIBS seam_load_support seam_openpi msgpackc-cxx Boost::headers)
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
