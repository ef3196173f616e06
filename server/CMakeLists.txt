# server/: one library per concern. Dependencies point inward:
#   common <- guidance <- runtime (the only LibTorch user)
#   common <- scheduler, sessions, preprocess, metrics (no LibTorch, no gRPC)
#   service ties them together and is the only library that sees gRPC.
add_subdirectory(common)
add_subdirectory(guidance)
add_subdirectory(runtime)
add_subdirectory(scheduler)
add_subdirectory(sessions)
add_subdirectory(preprocess)
add_subdirectory(metrics)
add_subdirectory(service)
