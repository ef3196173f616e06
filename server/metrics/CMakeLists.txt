# Server metrics: a Prometheus registry, live smoothness telemetry at chunk joins, the
# server's metric set, and a small HTTP endpoint for /metrics and /healthz. No LibTorch and
# no gRPC: the service feeds it plain numbers and serves the endpoint beside its own port.
#
# cpp-httplib comes from Debian (libcpp-httplib-dev) as a compiled library. Its pkg-config
# file carries the -DCPPHTTPLIB_*_SUPPORT flags the library was built with; they change
# class layouts, so every user of httplib.h must compile with them (the imported target
# does that). It is linked PRIVATE: the public headers never include httplib.h.
find_package(PkgConfig REQUIRED)
# The prefix is ours alone so another directory's pkg_check_modules cannot collide with it.
pkg_check_modules(SEAM_METRICS_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

add_library(seam_server_metrics
  metrics_registry.cc
  smoothness_telemetry.cc
  server_metrics.cc
  metrics_http_server.cc)
seam_target_defaults(seam_server_metrics)
target_compile_definitions(seam_server_metrics PRIVATE
  SEAM_SERVER_VERSION="${PROJECT_VERSION}")
target_link_libraries(seam_server_metrics
  PUBLIC seam_common Threads::Threads
  PRIVATE PkgConfig::SEAM_METRICS_HTTPLIB)

if(SEAM_BUILD_TESTS)
  add_executable(seam_server_metrics_test
    metrics_registry_test.cc
    smoothness_telemetry_test.cc
    server_metrics_test.cc
    metrics_http_server_test.cc)
  seam_target_defaults(seam_server_metrics_test)
  target_compile_definitions(seam_server_metrics_test PRIVATE
    SEAM_SERVER_VERSION="${PROJECT_VERSION}")
  # The HTTP test talks to the server with httplib::Client.
  target_link_libraries(seam_server_metrics_test PRIVATE
    seam_server_metrics PkgConfig::SEAM_METRICS_HTTPLIB GTest::gtest_main)
  gtest_discover_tests(seam_server_metrics_test)
endif()
