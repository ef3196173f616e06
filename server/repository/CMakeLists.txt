# The model repository on disk: its layout, version policies and version labels
# (docs/model-repository.md). No LibTorch, no gRPC.
add_library(seam_repository model_repository.cc)
seam_target_defaults(seam_repository)
target_link_libraries(seam_repository PUBLIC seam_common PRIVATE nlohmann_json::nlohmann_json spdlog::spdlog)  # spdlog brings fmt

seam_add_gtest(seam_repository_test SOURCES model_repository_test.cc LIBS seam_repository)
