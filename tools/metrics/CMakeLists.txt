# Smoothness metrics of executed action sequences (the seed paper's BJ, IJ, CD, AV_b).
add_library(seam_metrics smoothness_metrics.cc)
seam_target_defaults(seam_metrics)
target_link_libraries(seam_metrics PUBLIC Eigen3::Eigen)

seam_add_gtest(seam_metrics_test SOURCES smoothness_metrics_test.cc LIBS seam_metrics)
