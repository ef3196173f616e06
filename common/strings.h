// Small string helpers shared by the server and the tools.
//
// Contract
// - Trim(text): `text` without its leading and trailing ASCII whitespace (space, \t, \n,
//   \r, \f, \v); a view into `text`, so it must not outlive it. All whitespace gives "".
//   Whitespace inside the text is kept.
// Thread-safety: pure functions.
#pragma once

#include <string_view>

namespace seam {

std::string_view Trim(std::string_view text);

}  // namespace seam
