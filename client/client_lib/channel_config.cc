#include "client/client_lib/channel_config.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>

#include <cctype>
#include <cstdio>
#include <optional>

namespace seam {
namespace {

struct HostPort {
  std::string host;  // without brackets
  std::string port;
  bool bracketed = false;
};

std::string TargetName(size_t index, const std::string& target) {
  return "targets[" + std::to_string(index) + "] '" + target + "'";
}

Result<HostPort> SplitHostPort(const std::string& target, const std::string& name) {
  HostPort hp;
  std::string rest;
  if (!target.empty() && target.front() == '[') {
    const size_t close = target.find(']');
    if (close == std::string::npos) {
      return InvalidArgumentError(name + ": '[' without a closing ']'");
    }
    hp.host = target.substr(1, close - 1);
    hp.bracketed = true;
    rest = target.substr(close + 1);
    if (rest.empty() || rest.front() != ':') {
      return InvalidArgumentError(name + ": expected [address]:port");
    }
    hp.port = rest.substr(1);
  } else {
    const size_t colon = target.rfind(':');
    if (colon == std::string::npos) {
      return InvalidArgumentError(name + ": expected host:port");
    }
    hp.host = target.substr(0, colon);
    hp.port = target.substr(colon + 1);
    if (hp.host.find(':') != std::string::npos) {
      return InvalidArgumentError(name +
                                  ": with several targets each must be host:port or "
                                  "[ipv6]:port (a URI scheme or a bare IPv6 address is not)");
    }
  }
  if (hp.host.empty()) return InvalidArgumentError(name + ": empty host");
  if (hp.host.find('/') != std::string::npos) {
    return InvalidArgumentError(name + ": a host may not contain '/'");
  }
  bool digits = !hp.port.empty() && hp.port.size() <= 5;
  for (char c : hp.port) digits = digits && std::isdigit(static_cast<unsigned char>(c));
  if (!digits || std::stoi(hp.port) < 1 || std::stoi(hp.port) > 65535) {
    return InvalidArgumentError(name + ": port '" + hp.port + "' is not in 1..65535");
  }
  return hp;
}

// A target's candidate addresses, one per family (as text, without brackets).
struct Addresses {
  std::optional<std::string> v4;
  std::optional<std::string> v6;
};

Result<Addresses> Resolve(const HostPort& hp, const std::string& name) {
  Addresses out;
  unsigned char buffer[sizeof(struct in6_addr)];
  if (inet_pton(AF_INET6, hp.host.c_str(), buffer) == 1) {
    if (!hp.bracketed) return InvalidArgumentError(name + ": IPv6 addresses need [brackets]");
    out.v6 = hp.host;
    return out;
  }
  if (hp.bracketed) return InvalidArgumentError(name + ": [" + hp.host + "] is not IPv6");
  if (inet_pton(AF_INET, hp.host.c_str(), buffer) == 1) {
    out.v4 = hp.host;
    return out;
  }
  struct addrinfo hints {};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  struct addrinfo* found = nullptr;
  const int rc = getaddrinfo(hp.host.c_str(), nullptr, &hints, &found);
  if (rc != 0) {
    return InvalidArgumentError(name + ": cannot resolve host '" + hp.host +
                                "': " + gai_strerror(rc));
  }
  for (struct addrinfo* a = found; a != nullptr; a = a->ai_next) {
    char text[INET6_ADDRSTRLEN] = {};
    if (a->ai_family == AF_INET && !out.v4) {
      const auto* sin = reinterpret_cast<const struct sockaddr_in*>(a->ai_addr);
      if (inet_ntop(AF_INET, &sin->sin_addr, text, sizeof(text))) out.v4 = text;
    } else if (a->ai_family == AF_INET6 && !out.v6) {
      const auto* sin6 = reinterpret_cast<const struct sockaddr_in6*>(a->ai_addr);
      if (inet_ntop(AF_INET6, &sin6->sin6_addr, text, sizeof(text))) out.v6 = text;
    }
  }
  freeaddrinfo(found);
  if (!out.v4 && !out.v6) {
    return InvalidArgumentError(name + ": host '" + hp.host + "' has no IP address");
  }
  return out;
}

std::string JsonEscape(const std::string& text) {
  std::string out;
  for (char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char hex[8];
      std::snprintf(hex, sizeof(hex), "\\u%04x", static_cast<unsigned>(c));
      out += hex;
    } else {
      out += c;
    }
  }
  return out;
}

}  // namespace

Result<ChannelPlan> PlanChannel(const std::vector<std::string>& targets) {
  if (targets.empty()) return InvalidArgumentError("targets: at least one host:port is needed");
  for (size_t i = 0; i < targets.size(); ++i) {
    if (targets[i].empty()) return InvalidArgumentError(TargetName(i, targets[i]) + ": empty");
  }
  ChannelPlan plan;
  plan.probe_targets = targets;
  if (targets.size() == 1) {
    plan.target = targets.front();
    return plan;
  }
  std::vector<HostPort> parsed;
  std::vector<Addresses> resolved;
  bool all_v4 = true;
  bool all_v6 = true;
  for (size_t i = 0; i < targets.size(); ++i) {
    const std::string name = TargetName(i, targets[i]);
    SEAM_ASSIGN_OR_RETURN(HostPort hp, SplitHostPort(targets[i], name));
    SEAM_ASSIGN_OR_RETURN(Addresses addresses, Resolve(hp, name));
    all_v4 = all_v4 && addresses.v4.has_value();
    all_v6 = all_v6 && addresses.v6.has_value();
    parsed.push_back(std::move(hp));
    resolved.push_back(std::move(addresses));
  }
  if (!all_v4 && !all_v6) {
    return InvalidArgumentError(
        "targets: they mix IPv4-only and IPv6-only addresses, and one static gRPC target "
        "(ipv4: or ipv6:) holds one family");
  }
  plan.target = all_v4 ? "ipv4:" : "ipv6:";
  for (size_t i = 0; i < parsed.size(); ++i) {
    if (i > 0) plan.target += ',';
    if (all_v4) {
      plan.target += *resolved[i].v4 + ":" + parsed[i].port;
    } else {
      plan.target += "[" + *resolved[i].v6 + "]:" + parsed[i].port;
    }
  }
  return plan;
}

std::string ServiceConfigJson(bool health_checking, const std::string& health_service_name) {
  std::string json = R"({"loadBalancingConfig":[{"round_robin":{}}])";
  if (health_checking) {
    json += R"(,"healthCheckConfig":{"serviceName":")" + JsonEscape(health_service_name) +
            R"("})";
  }
  json += "}";
  return json;
}

}  // namespace seam
