// SplitHostPort: one "host:port" or "[ipv6]:port" address, as the server's listeners and the
// client's targets are written, split into its host and port.
//
// Contract
// - "host:port": the host is everything before the last ':' and may not contain another
//   ':' (a bare IPv6 address or a URI scheme such as "dns:///x:1" is refused: IPv6 goes in
//   brackets). "[address]:port": the host is the text between the brackets, returned
//   without them, with `bracketed` set; whether it is IPv6 is for the caller to check.
// - The host is non-empty and has no '/'. The port is 1 to 5 decimal digits with a value in
//   [min_port, 65535]: min_port 1 for a target to connect to, 0 for a listener that may ask
//   for a free port.
// - Errors are INVALID_ARGUMENT, "<what>: <reason>", where `what` names the address as the
//   caller's user wrote it (e.g. "--metrics '0.0.0.0'" or "targets[1] 'x'").
// Thread-safety: a pure function.
#pragma once

#include <string>
#include <string_view>

#include "common/status.h"

namespace seam {

struct HostPort {
  std::string host;  // without brackets
  int port = 0;
  bool bracketed = false;  // written as [host]:port
};

Result<HostPort> SplitHostPort(std::string_view address, std::string_view what, int min_port = 1);

}  // namespace seam
