# Guidance strategies. Pure C++ on float spans: no LibTorch here, so each strategy is
# exact, cheap (no per-op dispatch) and testable against hand-computed numbers. RTC's
# vector-Jacobian product is computed by the sampler (server/runtime) and handed in.
add_library(seam_guidance
  bid_selection.cc
  guidance_inputs.cc
  prefix_weights.cc
  rtc_guidance.cc
  vls_guidance.cc)
seam_target_defaults(seam_guidance)
target_link_libraries(seam_guidance PUBLIC seam_common)

seam_add_gtest(seam_guidance_test
  SOURCES bid_selection_test.cc prefix_weights_test.cc rtc_guidance_test.cc vls_guidance_test.cc
  LIBS seam_guidance)

find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(vls_guidance_benchmark vls_guidance_benchmark.cc)
  seam_target_defaults(vls_guidance_benchmark)
  target_link_libraries(vls_guidance_benchmark PRIVATE seam_guidance benchmark::benchmark)
endif()
