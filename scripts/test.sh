#!/usr/bin/env bash
# The README's test command: installs what is missing, builds everything, then runs
# every test: CTest (C++ unit and integration tests, which export the tiny test bundles
# through model_export first) and pytest for model_export. Exits non-zero on any failure.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
"$root/scripts/deps.sh" || exit 1
"$root/scripts/build.sh" || exit 1
source "$root/scripts/threads.sh"

status=0
echo "== ctest"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)" --timeout 900 || status=1

echo "== pytest (model_export)"
(cd "$root/model_export" && /usr/bin/python3 -m pytest -q -p no:cacheprovider) || status=1

if [ $status -ne 0 ]; then echo "TESTS FAILED"; else echo "ALL TESTS PASSED"; fi
exit $status
