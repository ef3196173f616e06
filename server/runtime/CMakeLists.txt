# The runtime: bundle loading, the prefix pass and the Euler loop. The only library
# besides guidance that sees LibTorch; no gRPC here.
add_library(seam_manifest bundle_manifest.cc file_checksum.cc)
seam_target_defaults(seam_manifest)
target_link_libraries(seam_manifest PUBLIC seam_common seam_guidance
                      PRIVATE nlohmann_json::nlohmann_json OpenSSL::Crypto)

add_library(seam_runtime
  action_expert.cc
  cpu_settings.cc
  device_loop.cc
  euler_sampler.cc
  model_bundle.cc
  row_noise.cc
  thread_config.cc
  torch_error.cc
  torchscript_modules.cc)
seam_target_defaults(seam_runtime)
target_link_libraries(seam_runtime PUBLIC seam_manifest seam_guidance seam_common torch
                      PRIVATE spdlog::spdlog ${CMAKE_DL_LIBS})
if(SEAM_WITH_CUDA)
  # CUDA graphs and pinned staging in DeviceLoopSampler (device_loop.cc).
  target_compile_definitions(seam_runtime PRIVATE SEAM_WITH_CUDA=1)
endif()

if(SEAM_BUILD_TESTS)
  seam_add_gtest(seam_runtime_test
    SOURCES bundle_manifest_test.cc cpu_settings_test.cc device_loop_test.cc euler_sampler_test.cc row_noise_test.cc torch_error_test.cc
    LIBS seam_runtime seam_test_support nlohmann_json::nlohmann_json)
endif()
