# Generic scheduling: the dynamic batcher handing batches to worker threads. No LibTorch,
# no gRPC: it is generic over the task type and the clock, and tested with plain structs
# and a fake clock.
add_library(seam_scheduler INTERFACE)
target_include_directories(seam_scheduler INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(seam_scheduler INTERFACE seam_common Threads::Threads)

seam_add_gtest(seam_scheduler_test SOURCES batch_scheduler_test.cc LIBS seam_scheduler)
