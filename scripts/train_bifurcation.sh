#!/usr/bin/env bash
# Regenerates the bifurcation demonstrations and retrains the committed policy bundle
# model_export/bundles/bifurcation (manifest.json, prefix.pt, expert.pt, train_log.jsonl,
# train_config.json) from fixed seeds.
#
#   scripts/train_bifurcation.sh [OUT_DIR]     (default: model_export/bundles/bifurcation)
#
# Demos: $SEAM_BUILD_DIR/client/sim/seam-demos (SEAM_BUILD_DIR defaults to build/; the
# target is built if missing), seed 1, 200 episodes per task, written to
# $SEAM_BUILD_DIR/bifurcation/demos.json. Training: the `bifurcation` config, seed 0, a
# fixed step count, on the CPU with Debian's torch (about 15-20 minutes on the idle 2-core
# machine). With the same demos, thread settings and torch build the weights are the same
# bit for bit; train_config.json records all three (the demos by SHA-256). Then a short
# closed-loop check runs if the simulator's C library was built.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$here/.."
build="${SEAM_BUILD_DIR:-$root/build}"
python="${SEAM_PYTHON:-/usr/bin/python3}"
out="$(realpath -m "${1:-$root/model_export/bundles/bifurcation}")"
demos_dir="$build/bifurcation"
demos="$demos_dir/demos.json"

seam_demos="$build/client/sim/seam-demos"
if [[ ! -x "$seam_demos" ]]; then
  echo "building seam-demos in $build"
  cmake --build "$build" --target seam-demos -j"$(nproc)"
fi
mkdir -p "$demos_dir"
"$seam_demos" --out "$demos" --episodes-per-task 200 --seed 1

# One OpenMP thread, OpenBLAS on both cores: the setting measured fastest for these shapes
# (see the thread settings in README.md and the timings in train_config.json). The
# thread counts are part of what makes the result reproducible.
export OMP_NUM_THREADS=1
export OPENBLAS_NUM_THREADS=2
cd "$root/model_export"
"$python" -m seam_export.train --demos "$demos" --out "$out" --config bifurcation --seed 0 \
  --prefix-steps 1000 --prefix-batch 64 --prefix-lr 2e-3 --prefix-warmup 50 \
  --steps 1000 --batch 32 --draws 2 --lr 2e-3 --warmup 50 --threads 1 --log-every 25 --eval-every 100

lib="$build/client/sim/libseam_sim_c.so"
if [[ -f "$lib" ]]; then
  "$python" -m seam_export.closed_loop --bundle "$out" --lib "$lib" --episodes-per-task 10
fi
echo "bundle ready in $out"
