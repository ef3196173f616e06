# client/: the client library (metrics and, later, the gRPC client), then the tools.
add_subdirectory(metrics)
add_subdirectory(tools)
