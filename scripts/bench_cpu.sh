#!/usr/bin/env bash
# Reproduces docs/performance.md's "CPU settings" tables: pi05-small whole requests
# (seam-bench service: three 224x224 images, SEAM, batch 1) and the full pi05 expert step
# (seam-bench denoise), each under the settings before issue 23 and after, in float32 and
# bfloat16; the bf16 accuracy against float32; the GEMM peak and each figure's share of it.
# Then the bifurcation policy closed loop, float32 against --compute-dtype bfloat16 on paired
# seeds (20 episodes per task, baseline and SEAM). Everything in one session, so the figures
# compare as ratios. ~12 minutes on 2 cores.
#   scripts/bench_cpu.sh [OUT_DIR] (default tools/results/bench/cpu)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
out="${1:-$root/tools/results/bench/cpu}"
"$root/scripts/deps.sh"
"$root/scripts/build.sh"
models="$build/models/cpu-bench"
mkdir -p "$out" "$models"
# Exported afresh every run (seconds each): the figures must be of today's module code.
export_bundle() {  # config dir [extra export flags]
  local config="$1" dir="$2"; shift 2
  rm -rf "$dir"
  (cd "$root/model_export" && /usr/bin/python3 -m seam_export.export --config "$config" --seed 0 --out "$dir" "$@")
}
export_bundle pi05-small "$models/pi05-small"
export_bundle pi05-small "$models/pi05-small-bf16" --dtype bfloat16
export_bundle pi05 "$models/pi05-expert" --parts expert
bench="$build/tools/seam-bench"
small="$models/pi05-small" expert="$models/pi05-expert"
# "before": the settings seam-server had before issue 23 (AVX2 kernels, glibc's allocator
# defaults, OpenMP 1 and OpenBLAS 2 whatever the dtype).
before=(--retain-freed-memory false)
before_threads=(--intra-op-threads 1 --blas-threads 2)
step=0; total=10
progress() { step=$((step + 1)); echo "== [$step/$total] $1 (elapsed ${SECONDS}s)"; }
progress "pi05-small float32, before"
ATEN_CPU_CAPABILITY=avx2 "$bench" "${before[@]}" service --model "$small" --warmup 2 --repeats 6 \
  "${before_threads[@]}" --json "$out/service_fp32_before.json"
progress "pi05-small float32, now"
"$bench" service --model "$small" --warmup 2 --repeats 6 --json "$out/service_fp32_now.json"
progress "pi05-small bfloat16 export, before"
ATEN_CPU_CAPABILITY=avx2 "$bench" "${before[@]}" service --model "$models/pi05-small-bf16" --warmup 2 \
  --repeats 6 "${before_threads[@]}" --json "$out/service_bf16_before.json"
progress "pi05-small float32 served as bfloat16, now"
"$bench" service --model "$small" --compute-dtype bfloat16 --warmup 2 --repeats 6 \
  --json "$out/service_bf16_now.json"
progress "pi05 expert float32, before"
ATEN_CPU_CAPABILITY=avx2 "$bench" "${before[@]}" denoise --model "$expert" --methods baseline,seam --warmup 1 \
  --repeats 5 --no-verify "${before_threads[@]}" --json "$out/denoise_pi05_fp32_before.json"
progress "pi05 expert float32, now"
"$bench" denoise --model "$expert" --methods baseline,seam --warmup 1 --repeats 5 --no-verify \
  --json "$out/denoise_pi05_fp32_now.json"
progress "pi05 expert served as bfloat16, now"
"$bench" denoise --model "$expert" --methods baseline,seam --warmup 1 --repeats 5 --no-verify \
  --compute-dtype bfloat16 --json "$out/denoise_pi05_bf16_now.json"
progress "bf16 accuracy against float32"
/usr/bin/python3 "$root/scripts/dtype_accuracy.py" "$small" "$models/pi05-small-bf16" --seeds 3 \
  --json "$out/accuracy_pi05-small.json"
progress "GEMM peak and shares"
/usr/bin/python3 "$root/scripts/cpu_peak.py" "$small" --service "$out/service_bf16_now.json" \
  --json "$out/peak_pi05-small_bf16.json"
/usr/bin/python3 "$root/scripts/cpu_peak.py" "$small" --service "$out/service_fp32_now.json" \
  --json "$out/peak_pi05-small_fp32.json"
/usr/bin/python3 "$root/scripts/cpu_peak.py" "$expert" --denoise "$out/denoise_pi05_bf16_now.json" \
  --json "$out/peak_pi05_bf16.json"
progress "bifurcation policy closed loop, float32 and bfloat16"
# The committed bundle's TorchScript predates mixed_precision.Linear in the chunk MLP; the
# same weights written by today's code serve in bf16 too (reexport checks float32 is unchanged).
mixed="$models/bifurcation-mixed"
(cd "$root/model_export" && /usr/bin/python3 -m seam_export.reexport --bundle bundles/bifurcation --out "$mixed")
cp "$root/model_export/bundles/bifurcation/train_config.json" "$mixed/"
for dtype in float32 bfloat16; do
  "$root/scripts/eval.sh" --bundle "$mixed" --out "$build/eval-cpu-$dtype" --server-flag "--compute-dtype=$dtype" \
    -- --methods baseline,seam --episodes-per-task 20 > "$build/eval-cpu-$dtype.log"
done
/usr/bin/python3 "$root/scripts/dtype_eval_compare.py" "$build/eval-cpu-float32/eval.json" \
  "$build/eval-cpu-bfloat16/eval.json" --json "$out/bifurcation_bf16_vs_fp32.json"
/usr/bin/python3 "$root/scripts/cpu_report.py" "$out" --markdown "$out/cpu.md"
echo "wrote $out/cpu.md in ${SECONDS}s"
