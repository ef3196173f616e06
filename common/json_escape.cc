#include "common/json_escape.h"

#include <nlohmann/json.hpp>

namespace seam {

std::string JsonQuoted(std::string_view text) {
  return nlohmann::json(std::string(text)).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string JsonEscaped(std::string_view text) {
  std::string quoted = JsonQuoted(text);
  return quoted.substr(1, quoted.size() - 2);
}

}  // namespace seam
