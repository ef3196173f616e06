#!/usr/bin/env bash
# Regenerates the bifurcation demonstrations and retrains the committed policy bundle
# model_export/bundles/bifurcation (manifest.json, prefix.pt, expert.pt, train_log.jsonl,
# train_config.json) from fixed seeds.
#
#   scripts/train_bifurcation.sh [OUT_DIR]     (default: model_export/bundles/bifurcation)
#
# Demos: $SEAM_BUILD_DIR/client/sim/seam-demos (SEAM_BUILD_DIR defaults to build/; it and
# libseam_sim_c.so are built first), seed 1, 200 episodes per task, written to
# $SEAM_DEMOS_DIR/demos.json (default $SEAM_BUILD_DIR/bifurcation). Training: the
# `bifurcation` config, seed 0, the simulator's top-view camera, a fixed step count, on the
# CPU with Debian's torch (26.3 minutes for the committed bundle on the idle 2-core
# machine, within the 30-minute budget; a step took 0.70-0.86 s on different days, which
# put 2500 steps at 31-38 minutes: see README.md). With the same
# demos, thread settings and torch build the weights are the same bit for bit;
# train_config.json records all three (the demos by SHA-256). Then a short in-process
# closed-loop check (seam_export.closed_loop, 10 episodes per task).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$here/.."
build="${SEAM_BUILD_DIR:-$root/build}"
python="${SEAM_PYTHON:-/usr/bin/python3}"
out="$(realpath -m "${1:-$root/model_export/bundles/bifurcation}")"
demos_dir="${SEAM_DEMOS_DIR:-$build/bifurcation}"
demos="$demos_dir/demos.json"

seam_demos="$build/client/sim/seam-demos"
lib="$build/client/sim/libseam_sim_c.so"
if [[ ! -f "$build/CMakeCache.txt" ]]; then
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release
fi
# The demo generator and the simulator library (whose top-view camera the trainer draws
# with); incremental, so cheap when they are current.
cmake --build "$build" --target seam-demos seam_sim_c -j"$(nproc)"
mkdir -p "$demos_dir"
"$seam_demos" --out "$demos" --episodes-per-task 200 --seed 1

# One OpenMP thread, OpenBLAS on both cores: the setting measured fastest for these shapes
# (see the thread settings in README.md and the timings in train_config.json). The
# thread counts are part of what makes the result reproducible.
export OMP_NUM_THREADS=1
export OPENBLAS_NUM_THREADS=2
cd "$root/model_export"
"$python" -m seam_export.train --demos "$demos" --out "$out" --config bifurcation --seed 0 \
  --camera top-view --sim-lib "$lib" \
  --prefix-steps 200 --prefix-batch 64 --prefix-lr 3e-3 --prefix-warmup 30 \
  --steps 2000 --batch 32 --draws 2 --lr 2e-3 --warmup 100 --min-lr-ratio 0.05 \
  --readout-weight 1.0 --ema-decay 0.995 --weight-decay 1e-4 --grad-clip 1.0 \
  --threads 1 --log-every 25 --eval-every 100 --holdout 0.05

"$python" -m seam_export.closed_loop --bundle "$out" --lib "$lib" --episodes-per-task 10
echo "bundle ready in $out"
