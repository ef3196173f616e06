#include "common/host_port.h"

namespace seam {

Result<HostPort> SplitHostPort(std::string_view address, std::string_view what, int min_port) {
  const std::string name(what);
  HostPort hp;
  std::string_view port;
  if (!address.empty() && address.front() == '[') {
    const size_t close = address.find(']');
    if (close == std::string_view::npos) return InvalidArgumentError(name + ": '[' without a closing ']'");
    hp.host = std::string(address.substr(1, close - 1));
    hp.bracketed = true;
    const std::string_view rest = address.substr(close + 1);
    if (rest.empty() || rest.front() != ':') return InvalidArgumentError(name + ": expected [address]:port");
    port = rest.substr(1);
  } else {
    const size_t colon = address.rfind(':');
    if (colon == std::string_view::npos) return InvalidArgumentError(name + ": expected host:port");
    hp.host = std::string(address.substr(0, colon));
    port = address.substr(colon + 1);
    if (hp.host.find(':') != std::string::npos) {
      return InvalidArgumentError(name +
                                  ": must be host:port or [ipv6]:port (a URI scheme or a bare IPv6 address is not)");
    }
  }
  if (hp.host.empty()) return InvalidArgumentError(name + ": empty host");
  if (hp.host.find('/') != std::string::npos) return InvalidArgumentError(name + ": a host may not contain '/'");
  bool digits = !port.empty() && port.size() <= 5;
  int value = 0;
  for (char c : port) {
    digits = digits && c >= '0' && c <= '9';
    if (digits) value = value * 10 + (c - '0');
  }
  if (!digits || value < min_port || value > 65535) {
    return InvalidArgumentError(name + ": port '" + std::string(port) + "' is not in " + std::to_string(min_port) +
                                "..65535");
  }
  hp.port = value;
  return hp;
}

}  // namespace seam
