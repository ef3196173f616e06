#!/usr/bin/env bash
# Reproduces the denoise table of docs/performance.md: exports pi05-small and the full pi05 expert (if
# not there yet), runs `seam-bench denoise` on each, then writes the Markdown table and the
# plot. Takes ~10 minutes on 2 cores; needs ~4 GB of disk and ~3 GB of memory.
#   scripts/bench_denoise.sh [OUT_DIR] (default tools/results/bench)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
out="${1:-$root/tools/results/bench}"
device="${SEAM_DEVICE:-cpu}"
"$root/scripts/deps.sh"
"$root/scripts/build.sh"
source "$root/scripts/threads.sh"
mkdir -p "$out" "$build/models"
export_if_missing() {  # config dir [extra export flags]
  local config="$1" dir="$2"; shift 2
  if [ ! -f "$dir/manifest.json" ]; then
    (cd "$root/model_export" && /usr/bin/python3 -m seam_export.export --config "$config" --seed 0 --out "$dir" "$@")
  fi
}
export_if_missing pi05-small "$build/models/pi05-small"
export_if_missing pi05 "$build/models/pi05-expert" --parts expert
bench="$build/tools/seam-bench"
"$bench" denoise --model "$build/models/pi05-small" --methods baseline,seam --device "$device" \
  --warmup 3 --repeats 30 --json "$out/denoise_${device}_pi05-small.json"
"$bench" denoise --model "$build/models/pi05-expert" --methods baseline,seam --device "$device" \
  --warmup 1 --repeats 12 --no-verify --json "$out/denoise_${device}_pi05.json"
/usr/bin/python3 "$root/scripts/bench_report.py" denoise \
  "$out/denoise_${device}_pi05-small.json" "$out/denoise_${device}_pi05.json" \
  --markdown "$out/denoise_${device}.md" --plot "$out/denoise_${device}.png"
echo "wrote $out/denoise_${device}.md and .png"
