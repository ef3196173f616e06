# common/: what the server, the client and the tools share. Each header opens with its
# contract; none includes anything from server/, client/ or tools/ (layering_includes).
#   status.h       Status / Result<T>: errors cross module boundaries as values
#   host_port.h    SplitHostPort: "host:port" / "[ipv6]:port"
#   strings.h      Trim
#   median.h       Median of a timing sample
#   micros.h       microsecond timers on the steady clock (header-only)
#   utf8.h         strict UTF-8 decoding and validation
#   json_escape.h  JSON string escaping, through nlohmann_json
# seam_common is installed with the client package (client/client_lib). nlohmann_json is
# header-only and used only inside json_escape.cc, so the package does not depend on it.
add_library(seam_common
  status.cc
  host_port.cc
  json_escape.cc
  median.cc
  strings.cc
  utf8.cc)
seam_target_defaults(seam_common)
target_link_libraries(seam_common PRIVATE $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)

seam_add_gtest(seam_common_test
  SOURCES status_test.cc host_port_test.cc json_escape_test.cc median_test.cc micros_test.cc strings_test.cc
          utf8_test.cc
  LIBS seam_common nlohmann_json::nlohmann_json)
