#!/usr/bin/env bash
# Exports the test bundles and the Python parity fixture into OUT_DIR (default
# build/test_data). Deterministic from fixed seeds; re-running rewrites them.
#   tiny/              the `tiny` config, seed 0
#   tiny_fault_raise/  expert.pt raises in forward (valid manifest and checksums)
#   tiny_fault_shape/  expert.pt returns [B, H-1, D]
#   tiny_expert_only/  no prefix.pt
#   parity/            parity.json + parity_tensors.pt from the reference sampler
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
out="${1:-$here/../build/test_data}"
python="${SEAM_PYTHON:-/usr/bin/python3}"
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-2}"
mkdir -p "$out"
cd "$here/../model_export"
export_bundle() { "$python" -m seam_export.export --config tiny --seed 0 "$@"; }
export_bundle --out "$out/tiny"
export_bundle --out "$out/tiny_fault_raise" --fault raise
export_bundle --out "$out/tiny_fault_shape" --fault bad-shape
export_bundle --out "$out/tiny_expert_only" --parts expert
"$python" -m seam_export.parity_fixture --bundle "$out/tiny" --out "$out/parity"
echo "test bundles ready in $out"
