# The model repository on disk: its layout, version policies and version labels
# (docs/model-repository.md). No LibTorch, no gRPC.
add_library(seam_repository model_repository.cc)
seam_target_defaults(seam_repository)
target_link_libraries(seam_repository PUBLIC seam_common PRIVATE nlohmann_json::nlohmann_json spdlog::spdlog)  # spdlog brings fmt

seam_add_gtest(seam_repository_test SOURCES model_repository_test.cc LIBS seam_repository)

# The routing table of loaded versions and the loader that keeps it in step with the
# repository (background loads, the version policy, labels, the memory budget). It holds
# engines through the torch-free PolicyEngine interface.
add_library(seam_model_manager served_models.cc model_manager.cc)
seam_target_defaults(seam_model_manager)
target_link_libraries(seam_model_manager PUBLIC seam_repository seam_engine_api PRIVATE spdlog::spdlog)

seam_add_gtest(seam_model_manager_test SOURCES served_models_test.cc model_manager_test.cc LIBS seam_model_manager)
