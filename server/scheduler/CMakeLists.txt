# Generic scheduling: a bounded work queue handing batches to worker threads. No LibTorch,
# no gRPC: it is generic over the task type and tested with plain structs.
add_library(seam_scheduler INTERFACE)
target_include_directories(seam_scheduler INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(seam_scheduler INTERFACE seam_common Threads::Threads)

if(SEAM_BUILD_TESTS)
  add_executable(seam_scheduler_test work_queue_test.cc)
  seam_target_defaults(seam_scheduler_test)
  target_link_libraries(seam_scheduler_test PRIVATE seam_scheduler GTest::gtest_main)
  gtest_discover_tests(seam_scheduler_test)
endif()
