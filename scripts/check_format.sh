#!/usr/bin/env bash
# Checks that every C++ file of the repository follows .clang-format (clang-format 14, the
# Debian package clang-format).
#
#   scripts/check_format.sh          every tracked .cc / .h file, nothing changed
#   scripts/check_format.sh --fix    reformat them in place instead
#
# Exit status 0 when clean, 1 with clang-format's findings printed when not.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
binary="$(command -v clang-format-14 || command -v clang-format || true)"
if [ -z "$binary" ]; then
  echo "check_format: clang-format not found (Debian package clang-format)" >&2
  exit 2
fi
mapfile -t files < <(git ls-files '*.cc' '*.h')
if [ "${1:-}" = "--fix" ]; then
  "$binary" -i "${files[@]}"
  echo "check_format: formatted ${#files[@]} files"
  exit 0
fi
if ! "$binary" --dry-run --Werror "${files[@]}" 2>/tmp/check_format.$$; then
  head -n 60 /tmp/check_format.$$
  count="$(grep -c 'error:' /tmp/check_format.$$ || true)"
  rm -f /tmp/check_format.$$
  echo "check_format: $count lines do not follow .clang-format (scripts/check_format.sh --fix)" >&2
  exit 1
fi
rm -f /tmp/check_format.$$
echo "check_format: all ${#files[@]} C++ files follow .clang-format"
