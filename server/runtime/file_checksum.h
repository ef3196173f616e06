// File checksums for bundle integrity (manifest `files.*.sha256`).
// Streams the file in 1 MiB blocks through OpenSSL's SHA-256, so a multi-GB expert is
// hashed without holding it in memory. Thread-safe.
#pragma once

#include <string>

#include "common/status.h"

namespace seam {

// Lower-case hex SHA-256 of the file's bytes. NOT_FOUND if it cannot be opened.
Result<std::string> Sha256OfFile(const std::string& path);

}  // namespace seam
