// Channel configuration for PolicyClient: the gRPC target string and service config that
// spread unary calls over several server replicas with gRPC's own mechanisms.
//
// Contract
// - One target: passed to gRPC untouched, so any gRPC target works ("host:port",
//   "dns:///name:port" whose name has several addresses, "unix:/path", "ipv4:a:1,b:2").
// - Several targets: each must be "host:port" or "[v6]:port". They become one static
//   multi-address target, "ipv4:a:p1,b:p2" or "ipv6:[a]:p1,[b]:p2", which gRPC's built-in
//   sockaddr resolver hands to the round_robin policy as one address list. IP literals pass
//   through; a host name is resolved once, here (getaddrinfo), to its first address of the
//   family every target has (IPv4 preferred). Such a list is never re-resolved: for DNS
//   discovery with re-resolution pass a single "dns:///" target instead.
// - The service config always selects round_robin (also for one target: a DNS name with
//   several addresses then balances too) and, when health checking is on, gRPC's
//   client-side health checking ("healthCheckConfig"): each replica's grpc.health.v1 Watch
//   stream decides whether it gets picks, so a replica that is warming up or draining
//   (NOT_SERVING) receives no calls while it stays connected.
// - Errors: INVALID_ARGUMENT naming the target ("targets[1] 'x': ...").
// Thread-safety: pure functions. PlanChannel may block in getaddrinfo for host names.
#pragma once

#include <string>
#include <vector>

#include "common/status.h"

namespace seam {

struct ChannelPlan {
  std::string target;                      // for grpc::CreateCustomChannel
  std::vector<std::string> probe_targets;  // the configured targets, one channel each for
                                           // per-replica health probes
};

Result<ChannelPlan> PlanChannel(const std::vector<std::string>& targets);

// {"loadBalancingConfig":[{"round_robin":{}}]} plus, when `health_checking`,
// "healthCheckConfig":{"serviceName":"<health_service_name>"} ("" = the whole server).
std::string ServiceConfigJson(bool health_checking, const std::string& health_service_name);

}  // namespace seam
