# Guidance strategies. Pure C++ on float spans: no LibTorch here, so each strategy is
# exact, cheap (no per-op dispatch) and testable against hand-computed numbers.
add_library(seam_guidance vls_guidance.cc)
seam_target_defaults(seam_guidance)
target_link_libraries(seam_guidance PUBLIC seam_common)

seam_add_gtest(seam_guidance_test SOURCES vls_guidance_test.cc LIBS seam_guidance)

find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(vls_guidance_benchmark vls_guidance_benchmark.cc)
  seam_target_defaults(vls_guidance_benchmark)
  target_link_libraries(vls_guidance_benchmark PRIVATE seam_guidance benchmark::benchmark)
endif()
