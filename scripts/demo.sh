#!/usr/bin/env bash
# The README's demo command: installs what is missing, builds everything, exports the
# default model bundle if it is not there yet, and samples chunks in-process, printing
# the baseline against SEAM (smoothness at chunk boundaries and denoising cost).
#   scripts/demo.sh [--config tiny|pi05-small] [seam-demo flags...]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
config="pi05-small"
if [ "${1:-}" = "--config" ]; then config="$2"; shift 2; fi
"$root/scripts/deps.sh"
"$root/scripts/build.sh"
source "$root/scripts/threads.sh"
bundle="$build/models/$config"
if [ ! -f "$bundle/manifest.json" ]; then
  echo "== exporting the $config bundle to $bundle"
  (cd "$root/model_export" && /usr/bin/python3 -m seam_export.export --config "$config" --seed 0 --out "$bundle")
fi
echo "== seam-demo on $bundle"
"$build/client/tools/seam-demo" --model "$bundle" "$@"
