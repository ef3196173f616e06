add_library(seam_common status.cc)
seam_target_defaults(seam_common)

seam_add_gtest(seam_common_test SOURCES status_test.cc LIBS seam_common)
