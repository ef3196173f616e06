#!/usr/bin/env bash
# Regenerates the bifurcation demonstrations and retrains a policy bundle from fixed seeds
# (manifest.json, prefix.pt, expert.pt, train_log.jsonl, train_config.json,
# training_curve.json), then the reference ceiling if asked.
#
#   scripts/train_bifurcation.sh [--config bifurcation-label-mlp|bifurcation-label-mlp-h50|
#                                 bifurcation-mlp|bifurcation] [--ceiling] [OUT_DIR]
#
# OUT_DIR defaults to model_export/bundles/bifurcation (the committed bundle). The configs
# (docs/benchmark.md):
#   bifurcation-label-mlp (default, committed): π0.5's bundle contract around a 4 x 512 flow
#     MLP, the task keyed on the whole label; 80 000 steps of 256 samples, about 40 minutes
#     on one core;
#   bifurcation-label-mlp-h50 (committed as model_export/bundles/bifurcation-h50): the same at
#     the paper's H = 50; the 80 000-step recipe, then a warm restart to 160 000 steps (the
#     learning rate follows a 160 000-step cosine from step 80 000), about 70 minutes;
#   bifurcation-mlp: the same MLP with the task as a mean of token embeddings; 56 000 steps
#     of 256 samples, about 30 minutes;
#   bifurcation: π0.5's layer structure at toy size (2-layer prefix LM, 2-layer adaRMS expert
#     reading the chunk as one token, the 16-px top view); 28 000 steps of 128 x 8 samples,
#     about 85 minutes on one core.
# Both: workspace state bounds, bf16 autocast, AdamW with warm-up and cosine decay, an EMA,
# one thread. Demos: $SEAM_BUILD_DIR/tools/sim/seam-demos (SEAM_BUILD_DIR defaults to
# build/; it and libseam_sim_c.so are built first), seed 1, 200 episodes per task, in
# $SEAM_DEMOS_DIR/demos.json (default $SEAM_BUILD_DIR/bifurcation). Resumable: checkpoints
# go to $SEAM_TRAIN_DIR (default $SEAM_DEMOS_DIR/train-CONFIG) and running the script again
# continues from the last one, with the same weights bit for bit as an uninterrupted run
# (same demos, thread settings and torch build; train_config.json records all three, the
# demos by SHA-256). Snapshots are measured by seam_export.train_curve on development seeds
# (disjoint from seam-eval's) and the best becomes the bundle. --ceiling also trains
# seam_export.mlp_ceiling (about 20 minutes) and writes its report to
# tools/results/eval/ceiling.json, where scripts/eval.sh --full picks it up.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$here/.."
build="${SEAM_BUILD_DIR:-$root/build}"
python="${SEAM_PYTHON:-/usr/bin/python3}"
config="bifurcation-label-mlp"
ceiling=0
while [ $# -gt 0 ]; do
  case "$1" in
    --config) config="$2"; shift 2 ;;
    --ceiling) ceiling=1; shift ;;
    -*) echo "train_bifurcation.sh: unknown option '$1'" >&2; exit 2 ;;
    *) break ;;
  esac
done
out="$(realpath -m "${1:-$root/model_export/bundles/bifurcation}")"
demos_dir="${SEAM_DEMOS_DIR:-$build/bifurcation}"
demos="$demos_dir/demos.json"
train_dir="${SEAM_TRAIN_DIR:-$demos_dir/train-$config}"
case "$config" in
  bifurcation-label-mlp|bifurcation-label-mlp-h50)
    recipe=(--camera none --steps 80000 --batch 256 --draws 1 --log-every 500 --eval-every 2000
            --checkpoint-every 4000 --snapshot-every 8000) ;;
  bifurcation-mlp)
    recipe=(--camera none --steps 56000 --batch 256 --draws 1 --log-every 500 --eval-every 2000
            --checkpoint-every 4000 --snapshot-every 4000) ;;
  bifurcation)
    recipe=(--camera top-view --sim-lib "$build/tools/sim/libseam_sim_c.so" --steps 28000 --batch 128
            --draws 8 --log-every 100 --eval-every 500 --checkpoint-every 1000 --snapshot-every 2000) ;;
  *) echo "train_bifurcation.sh: --config must be bifurcation-label-mlp, bifurcation-label-mlp-h50, bifurcation-mlp or bifurcation, got '$config'" >&2
     exit 2 ;;
esac

seam_demos="$build/tools/sim/seam-demos"
lib="$build/tools/sim/libseam_sim_c.so"
if [[ ! -f "$build/CMakeCache.txt" ]]; then
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release
fi
# The demo generator and the simulator library (whose top-view camera the trainer draws
# with); incremental, so cheap when they are current.
cmake --build "$build" --target seam-demos seam_sim_c -j"$(nproc)"
mkdir -p "$demos_dir"
"$seam_demos" --out "$demos" --episodes-per-task 200 --seed 1

# One thread for everything: bf16 matmuls run on oneDNN's OpenMP pool, the few fp32 ones on
# OpenBLAS; with one of each the run is reproducible, and the second core stays free for
# the reference ceiling (seam_export.mlp_ceiling) or the build. The thread counts are part
# of what makes the result reproducible.
export OMP_NUM_THREADS=1
export OPENBLAS_NUM_THREADS=1
cd "$root/model_export"
common=(--demos "$demos" --out "$out" --config "$config" --seed 0
  --state-bounds workspace --autocast bf16 --lr 1e-3 --warmup 500 --min-lr-ratio 0.05
  --ema-decay 0.999 --weight-decay 1e-4 --grad-clip 1.0 --threads 1 --holdout 0.05
  --checkpoint-dir "$train_dir" --resume)
if [ "$config" = "bifurcation-label-mlp-h50" ]; then
  # H = 50: the 80 000-step recipe of H = 30, then a warm restart to 160 000 steps (the
  # learning rate follows a 160 000-step cosine from step 80 000 on). The first stage is
  # marked done so that a resumed run goes straight to the second.
  if [ ! -f "$train_dir/stage1-80000.done" ]; then
    "$python" -m seam_export.train "${common[@]}" "${recipe[@]}"
    touch "$train_dir/stage1-80000.done"
  fi
  recipe=("${recipe[@]/80000/160000}")
  "$python" -m seam_export.train "${common[@]}" "${recipe[@]}" --extend-from 80000
else
  "$python" -m seam_export.train "${common[@]}" "${recipe[@]}"
fi

"$python" -m seam_export.train_curve --checkpoint-dir "$train_dir" --bundle "$out" --lib "$lib" \
  --episodes-per-task 20 --seed-base 2000000 --select
"$python" -m seam_export.closed_loop --bundle "$out" --lib "$lib" --episodes-per-task 10
echo "bundle ready in $out"
if [ $ceiling -eq 1 ]; then
  "$python" -m seam_export.mlp_ceiling --demos "$demos" --lib "$lib" \
    --out "$root/tools/results/eval/ceiling.json" --steps 64000 --batch 256 --log-every 2000 \
    --episodes-per-task 50
fi
