#!/usr/bin/env bash
# Exports the test bundles and the Python parity fixture into OUT_DIR (default
# build/test_data). Deterministic from fixed seeds; re-running rewrites them.
#   tiny/              the `tiny` config, seed 0
#   tiny_fault_raise/  expert.pt raises in forward (valid manifest and checksums)
#   tiny_fault_shape/  expert.pt returns [B, H-1, D]
#   tiny_expert_only/  no prefix.pt
#   tiny_bf16/         the same weights stored in bf16 (norms fp32), as GPU bundles are
#   parity/            parity.json + parity_tensors.pt from the reference sampler
#   synthetic_ckpt/    a tiny checkpoint in openpi's layout (safetensors, norm stats,
#                      SentencePiece model), written by our own writer
#   imported_libero/   that checkpoint imported with the LIBERO profile
#   import_reference.json  what serving imported_libero must answer (tokens and a chunk)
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
export_bundle --out "$out/tiny_bf16" --dtype bfloat16
"$python" -m seam_export.parity_fixture --bundle "$out/tiny" --out "$out/parity"
"$python" -m seam_export.synthetic_checkpoint --config tiny --seed 5 --asset-id libero --out "$out/synthetic_ckpt"
"$python" -m seam_export.import_checkpoint --checkpoint "$out/synthetic_ckpt" --asset-id libero \
  --tokenizer "$out/synthetic_ckpt/tokenizer.model" --profile libero --config tiny --strict \
  --out "$out/imported_libero"
"$python" tests/make_import_reference.py --bundle "$out/imported_libero" --out "$out/import_reference.json"
echo "test bundles ready in $out"
