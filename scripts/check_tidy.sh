#!/usr/bin/env bash
# Runs clang-tidy (.clang-tidy's checks) on the C++ lines a change touches, as
# scripts/check_format.sh does for .clang-format: findings on older lines are not reported.
#
#   scripts/check_tidy.sh [BASE]   lines of .cc files changed since BASE (default HEAD~1)
#
# Needs a configured build tree for its compile database and generated headers
# ($SEAM_BUILD_DIR, default build/: scripts/test.sh leaves one). Exit status 0 when clean,
# 1 with the findings printed, 2 on a usage error or a missing tool.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
root="$PWD"
build="${SEAM_BUILD_DIR:-$root/build}"
source scripts/change_base.sh
change_base check_tidy "$@"
diff_tool="$(command -v clang-tidy-diff-14.py || command -v clang-tidy-diff || true)"
tidy="$(command -v clang-tidy-14 || command -v clang-tidy || true)"
if [ -z "$diff_tool" ] || [ -z "$tidy" ]; then
  echo "check_tidy: clang-tidy not found (Debian package clang-tidy)" >&2
  exit 2
fi
if [ ! -f "$build/compile_commands.json" ]; then
  echo "check_tidy: no $build/compile_commands.json (configure and build first: scripts/build.sh)" >&2
  exit 2
fi
# The database is GCC's: clang must not stop on GCC-only warning flags.
out="$(git diff -U0 --no-color "$base" -- '*.cc' |
  "$diff_tool" -p1 -path "$build" -clang-tidy-binary "$tidy" -regex '.*\.cc$' -j "$(nproc)" -quiet \
    -extra-arg=-Wno-unknown-warning-option 2>&1 || true)"
findings="$(printf '%s\n' "$out" | grep -E '(warning|error): ' || true)"
if [ -z "$findings" ]; then
  echo "check_tidy: clean since $base"
  exit 0
fi
printf '%s\n' "$out"
echo "check_tidy: the findings above are on lines changed since $base (.clang-tidy)" >&2
exit 1
