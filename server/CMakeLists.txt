# server/: one library per concern. Dependencies point inward:
#   common (top-level common/: shared with the client) <- guidance <- runtime (LibTorch)
#   common <- scheduler, sessions, preprocess, metrics (no LibTorch, no gRPC)
#   runtime, preprocess, guidance <- engine (TorchPolicyEngine; with runtime, the only LibTorch users)
#   service ties the rest together, is the only library that sees gRPC, and links no LibTorch:
#   it calls the engine through PolicyEngine (server/service/policy_engine.h); seam-server
#   links both.
add_subdirectory(guidance)
add_subdirectory(runtime)
add_subdirectory(scheduler)
add_subdirectory(sessions)
add_subdirectory(repository)
add_subdirectory(preprocess)
add_subdirectory(metrics)
add_subdirectory(service)
add_subdirectory(engine)
add_subdirectory(openpi)
