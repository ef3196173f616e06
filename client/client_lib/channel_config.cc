#include "client/client_lib/channel_config.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>

#include <optional>
#include <string>

#include "common/host_port.h"
#include "common/json_escape.h"

namespace seam {
namespace {

std::string TargetName(size_t index, const std::string& target) {
  return "targets[" + std::to_string(index) + "] '" + target + "'";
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
    return InvalidArgumentError(name + ": cannot resolve host '" + hp.host + "': " + gai_strerror(rc));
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
      plan.target += *resolved[i].v4 + ":" + std::to_string(parsed[i].port);
    } else {
      plan.target += "[" + *resolved[i].v6 + "]:" + std::to_string(parsed[i].port);
    }
  }
  return plan;
}

std::string ServiceConfigJson(bool health_checking, const std::string& health_service_name) {
  std::string json = R"({"loadBalancingConfig":[{"round_robin":{}}])";
  if (health_checking) {
    json += R"(,"healthCheckConfig":{"serviceName":")" + JsonEscaped(health_service_name) + R"("})";
  }
  json += "}";
  return json;
}

}  // namespace seam
