#include "server/runtime/torch_error.h"

#include <c10/util/Exception.h>

#include <vector>

namespace seam {

std::string SummarizeTorchError(std::string_view message) {
  constexpr std::string_view kInterpreterBanner = "The following operation failed in the TorchScript interpreter";
  if (message.find(kInterpreterBanner) == std::string_view::npos) {
    // Plain c10 errors may still append a C++ backtrace after the first line break.
    const size_t backtrace = message.find("\nException raised from");
    return std::string(message.substr(0, backtrace));
  }
  // Keep the last non-empty line: the Python-side exception, e.g. "RuntimeError: ...".
  size_t end = message.size();
  while (end > 0) {
    size_t begin = message.rfind('\n', end - 1);
    begin = (begin == std::string_view::npos) ? 0 : begin + 1;
    std::string_view line = message.substr(begin, end - begin);
    while (!line.empty() && (line.back() == ' ' || line.back() == '\r')) line.remove_suffix(1);
    if (!line.empty()) return std::string(line);
    if (begin == 0) break;
    end = begin - 1;
  }
  return std::string(message);
}

Status CurrentExceptionToStatus(std::string_view what, StatusCode code) {
  std::string detail;
  try {
    throw;
  } catch (const c10::Error& e) {
    detail = SummarizeTorchError(e.what_without_backtrace());
  } catch (const std::exception& e) {
    detail = SummarizeTorchError(e.what());
  } catch (...) {
    detail = "unknown exception";
  }
  return Status(code, std::string(what) + ": " + detail);
}

}  // namespace seam
