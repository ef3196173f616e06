# Server metrics: the server's metric set on prometheus-cpp, live smoothness telemetry at
# chunk joins, and a small HTTP endpoint for /metrics and /healthz. No LibTorch and no
# gRPC: the service feeds it plain numbers and serves the endpoint beside its own port.
#
# prometheus-cpp comes from Debian (prometheus-cpp-dev 1.0.1). Only its core library is
# used (registry, metric types, TextSerializer); its pull exposer (civetweb) and push
# gateway are not. It is linked PUBLIC: the public headers hand out its metric types.
# (Its CMake package still looks for civetweb, zlib and curl, which prometheus-cpp-dev
# depends on.)
#
# cpp-httplib comes from Debian (libcpp-httplib-dev) as a compiled library. Its pkg-config
# file carries the -DCPPHTTPLIB_*_SUPPORT flags the library was built with; they change
# class layouts, so every user of httplib.h must compile with them (the imported target
# does that). It is linked PRIVATE: the public headers never include httplib.h.
find_package(prometheus-cpp CONFIG REQUIRED)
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
  PUBLIC seam_common prometheus-cpp::core Threads::Threads
  PRIVATE PkgConfig::SEAM_METRICS_HTTPLIB)

if(SEAM_BUILD_TESTS)
  # The HTTP test talks to the server with httplib::Client.
  seam_add_gtest(seam_server_metrics_test
    SOURCES metrics_registry_test.cc smoothness_telemetry_test.cc server_metrics_test.cc
            server_metrics_golden_test.cc metrics_http_server_test.cc
    LIBS seam_server_metrics PkgConfig::SEAM_METRICS_HTTPLIB)
  target_compile_definitions(seam_server_metrics_test PRIVATE SEAM_SERVER_VERSION="${PROJECT_VERSION}")
endif()
