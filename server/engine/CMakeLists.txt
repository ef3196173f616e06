# The engine: TorchPolicyEngine, the PolicyEngine over a LibTorch ModelBundle (preprocess,
# prefix pass, guided Euler loop, unnormalize), and LoadTorchPolicyEngine, its factory behind
# a torch-free header. No gRPC and no proto here: the service (server/service) sees the
# engine only through policy_engine.h (seam_engine_api). Only the seam-server executable, the
# tools and the tests link seam_engine.
add_library(seam_engine
  engine_loader.cc
  torch_policy_engine.cc)
seam_target_defaults(seam_engine)
target_link_libraries(seam_engine
  PUBLIC seam_engine_api seam_runtime seam_preprocess seam_guidance seam_common
  PRIVATE spdlog::spdlog)
