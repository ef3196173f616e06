# Generic scheduling: a bounded work queue handing batches to worker threads. No LibTorch,
# no gRPC: it is generic over the task type and tested with plain structs.
add_library(seam_scheduler INTERFACE)
target_include_directories(seam_scheduler INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(seam_scheduler INTERFACE seam_common Threads::Threads)

seam_add_gtest(seam_scheduler_test SOURCES work_queue_test.cc LIBS seam_scheduler)
