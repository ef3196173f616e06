# Sourced by scripts/check_format.sh and scripts/check_tidy.sh: the commit their check
# compares the working tree with.
#
#   change_base NAME [BASE]   sets $base to BASE, or HEAD~1 (the last commit) when none is
#                             given. With no BASE and no parent commit (a root or shallow
#                             clone) it prints "NAME: skipped" and exits 0; a BASE that is
#                             not a commit exits 2.
change_base() {
  local name="$1"
  base="${2:-HEAD~1}"
  if [ $# -lt 2 ] && ! git rev-parse --verify --quiet "$base^{commit}" >/dev/null; then
    echo "$name: skipped (no parent commit: a root or shallow clone)"
    exit 0
  fi
  if ! git rev-parse --verify --quiet "$base^{commit}" >/dev/null; then
    echo "$name: '$base' is not a commit (a shallow clone has no HEAD~1: pass a base)" >&2
    exit 2
  fi
}
