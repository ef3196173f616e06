#!/usr/bin/env bash
# Checks that the C++ lines a change touches follow .clang-format (git clang-format, so lines
# the change did not touch are never reformatted: the older code is not all in the style yet).
#
#   scripts/check_format.sh [BASE]     lines changed since BASE (default: HEAD~1, the last commit;
#                                      before pushing a branch, pass its branch point)
#   scripts/check_format.sh --fix [BASE]   reformat those lines in place instead
#
# Exit status 0 when clean, 1 with the diff printed when not, 2 on a usage error.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
fix=0
if [ "${1:-}" = "--fix" ]; then fix=1; shift; fi
source scripts/change_base.sh
change_base check_format "$@"
tool="$(command -v git-clang-format-14 || command -v git-clang-format || true)"
if [ -z "$tool" ]; then
  echo "check_format: git-clang-format not found (Debian package clang-format)" >&2
  exit 2
fi
binary="$(command -v clang-format-14 || command -v clang-format)"
# --diff works on the working tree as it is (unstaged edits included); the fix applies it.
out="$("$tool" --binary "$binary" --extensions cc,h --diff "$base" || true)"
case "$out" in
  ""|"no modified files to format"|"clang-format did not modify any files") echo "check_format: clean since $base"; exit 0 ;;
esac
if [ $fix -eq 1 ]; then
  printf '%s\n' "$out" | git apply -
  echo "check_format: reformatted the lines changed since $base"
  exit 0
fi
echo "$out"
echo "check_format: the lines above, changed since $base, do not follow .clang-format (scripts/check_format.sh --fix $base)" >&2
exit 1
