# Tools built on the libraries. The in-process ones (denoise benchmark, local demo) link
# the runtime directly; the networked ones arrive with the client library.
add_library(seam_tool_support common/progress.cc common/machine_info.cc)
seam_target_defaults(seam_tool_support)

add_library(seam_denoise_benchmark seam_bench/denoise_benchmark.cc)
seam_target_defaults(seam_denoise_benchmark)
target_link_libraries(seam_denoise_benchmark PUBLIC seam_runtime seam_guidance seam_tool_support)

add_executable(seam-bench seam_bench/main.cc)
seam_target_defaults(seam-bench)
target_link_libraries(seam-bench PRIVATE seam_denoise_benchmark CLI11::CLI11
                      nlohmann_json::nlohmann_json spdlog::spdlog)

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
