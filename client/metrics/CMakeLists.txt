# Smoothness metrics of executed action sequences (the seed paper's BJ, IJ, CD, AV_b).
add_library(seam_metrics smoothness_metrics.cc)
seam_target_defaults(seam_metrics)
target_link_libraries(seam_metrics PUBLIC Eigen3::Eigen)

if(SEAM_BUILD_TESTS)
  add_executable(seam_metrics_test smoothness_metrics_test.cc)
  seam_target_defaults(seam_metrics_test)
  target_link_libraries(seam_metrics_test PRIVATE seam_metrics GTest::gtest_main)
  gtest_discover_tests(seam_metrics_test)
endif()
