add_library(seam_common status.cc)
seam_target_defaults(seam_common)

if(SEAM_BUILD_TESTS)
  add_executable(seam_common_test status_test.cc)
  seam_target_defaults(seam_common_test)
  target_link_libraries(seam_common_test PRIVATE seam_common GTest::gtest_main)
  gtest_discover_tests(seam_common_test)
endif()
