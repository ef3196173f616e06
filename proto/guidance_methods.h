// The guidance methods: one table of their names, wire enum values and costs, for everything
// that parses or prints a method (the service, the openpi endpoint, seam-cli, seam-bench,
// seam-eval).
//
// Contract
// - kGuidanceMethods lists every method a request can name, in the order GetMetadata lists
//   them, then seam-eval's client-side ones:
//     name         method (seam.v1.GuidanceMethod)       tail   backward   client-side
//     baseline     GUIDANCE_METHOD_NONE                   no     no         no
//     seam         GUIDANCE_METHOD_SEAM                   yes    no         no
//     seam-paper   GUIDANCE_METHOD_SEAM_PAPER             yes    no         no
//     rtc          GUIDANCE_METHOD_RTC                    yes    yes        no
//     rtc-nojac    GUIDANCE_METHOD_RTC_NO_JACOBIAN        yes    no         no
//     bid          GUIDANCE_METHOD_BID                    yes    no         no
//     act-te       GUIDANCE_METHOD_UNSPECIFIED            no     no         yes
//   needs_tail: it joins the new chunk to the previous chunk's unexecuted tail (without one
//   the server runs the baseline and says so). backward_pass: each Euler step costs a
//   vector-Jacobian product through the expert. client_side: the client implements it over
//   baseline requests (ACT temporal ensembling), so it has no wire value and the server
//   never sees its name.
// - Names are lower-case ASCII and unique; every server-side entry has a distinct enum
//   value. GUIDANCE_METHOD_UNSPECIFIED (the server's default) has no entry.
// - "seam-paper" is SEAM at the seed paper's setting: the service runs it as SEAM.
// Thread-safety: constant data and pure functions. Nothing blocks.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "seam/v1/policy.pb.h"

namespace seam {

struct GuidanceMethodInfo {
  std::string_view name;
  seam::v1::GuidanceMethod method;
  bool needs_tail;
  bool backward_pass;
  bool client_side;
};

inline constexpr GuidanceMethodInfo kGuidanceMethods[] = {
    {"baseline", seam::v1::GUIDANCE_METHOD_NONE, false, false, false},
    {"seam", seam::v1::GUIDANCE_METHOD_SEAM, true, false, false},
    {"seam-paper", seam::v1::GUIDANCE_METHOD_SEAM_PAPER, true, false, false},
    {"rtc", seam::v1::GUIDANCE_METHOD_RTC, true, true, false},
    {"rtc-nojac", seam::v1::GUIDANCE_METHOD_RTC_NO_JACOBIAN, true, false, false},
    {"bid", seam::v1::GUIDANCE_METHOD_BID, true, false, false},
    {"act-te", seam::v1::GUIDANCE_METHOD_UNSPECIFIED, false, false, true},
};

// The entry named `name` (client-side ones included), or nullptr.
const GuidanceMethodInfo* FindGuidanceMethod(std::string_view name);
// The server-side entry for `method`, or nullptr (UNSPECIFIED and unknown values).
const GuidanceMethodInfo* FindGuidanceMethod(seam::v1::GuidanceMethod method);
// The name of `method`, or `otherwise` for UNSPECIFIED and unknown values.
std::string_view GuidanceMethodNameOr(seam::v1::GuidanceMethod method, std::string_view otherwise);

// The server-side method named `name`; nullptr for a client-side or unknown name.
const GuidanceMethodInfo* FindServerGuidanceMethod(std::string_view name);

// The server-side names in table order ("baseline", "seam", ...), and the client-side ones
// after them when `with_client_side`.
std::vector<std::string> GuidanceMethodNames(bool with_client_side = false);
// The same names joined by `separator`, for error messages and help ("baseline, seam, ...").
std::string JoinedGuidanceMethodNames(std::string_view separator = ", ", bool with_client_side = false);

}  // namespace seam
