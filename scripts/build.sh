#!/usr/bin/env bash
# Configures and builds everything (Release, -Wall -Wextra -Werror) into $SEAM_BUILD_DIR
# (default build/). Extra arguments go to CMake, e.g. -DSEAM_SANITIZE=address,undefined.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
generator=()
if command -v ninja >/dev/null 2>&1; then generator=(-G Ninja); fi
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" "${generator[@]}" -DCMAKE_BUILD_TYPE="${SEAM_BUILD_TYPE:-Release}" "$@"
elif [ $# -gt 0 ]; then
  cmake -S "$root" -B "$build" "$@"
fi
# Each LibTorch translation unit needs ~1 GB to compile; one job per core is safe here.
cmake --build "$build" -j "${SEAM_JOBS:-$(nproc)}"
