#!/usr/bin/env bash
# Closed-loop evaluation on the bifurcation suite: starts seam-server on a bundle, runs
# seam-eval against it, writes the report (tables + plots) and always stops the server.
#
#   scripts/eval.sh --quick            20 episodes per task: the baseline, SEAM at the
#                                      server's (recommended) setting and SEAM at the
#                                      paper's (seam-paper), paired (the demo)
#   scripts/eval.sh --full             the documented run: >= 50 episodes per task of
#                                      baseline, act-te, rtc, rtc-nojac, bid, seam,
#                                      seam-paper and three seam-paper row subsets, plus
#                                      the lambda-dims and window ablations at 20 per task;
#                                      results in tools/results/eval/
#   scripts/eval.sh [options] [-- seam-eval flags]   anything else, e.g.
#   scripts/eval.sh --out /tmp/e -- --methods baseline,seam:lambda=0.2 --episodes-per-task 5
#
# Options: --bundle DIR (default model_export/bundles/bifurcation), --out DIR, --workers W
# (server model workers), --parallel P (episodes in flight), --server-flag FLAG (passed to
# seam-server; repeatable, e.g. --server-flag --compute-dtype=bfloat16). Environment: SEAM_BUILD_DIR
# (default build/); the binaries are built there if missing.
#
# Threads, for a 2-core machine: the bifurcation model is small (a 128-wide, 4-layer
# expert), so one request cannot use two cores well. Each of W = 2 server workers runs one
# request on one core (intra-op 1, OpenBLAS 1), and P = 4 episodes in flight keep both
# workers busy while the client steps the simulator and encodes the next observation.
# More in flight only lengthens the queue. On more cores: W = cores, P = 2 W.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
bundle="$root/model_export/bundles/bifurcation"
out=""
mode="custom"
cores="$(nproc)"
workers="$cores"
parallel=$((2 * cores))
eval_args=()
server_flags=()
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) mode="quick"; shift ;;
    --full) mode="full"; shift ;;
    --bundle) bundle="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --workers) workers="$2"; shift 2 ;;
    --parallel) parallel="$2"; shift 2 ;;
    --server-flag) server_flags+=("$2"); shift 2 ;;
    --) shift; eval_args+=("$@"); break ;;
    -h|--help) sed -n '2,23p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "eval.sh: unknown option '$1' (seam-eval flags go after --)" >&2; exit 2 ;;
  esac
done

case "$mode" in
  quick)
    out="${out:-$build/eval-quick}"
    eval_args=(--methods baseline,seam,seam-paper --episodes-per-task 20 "${eval_args[@]}") ;;
  full)
    out="${out:-$root/tools/results/eval}"
    # Ablation rows keep only their summaries: their episodes' arrays would triple the file.
    # seam is the server's default (the recommended setting), seam-paper the paper's; the
    # three seam-paper rows after them guide only the join (rows 1-2), only the executed rows
    # (1..K) and only the unexecuted overlap (K+1..M), for the row-by-row analysis.
    eval_args=(--methods baseline,act-te,rtc,rtc-nojac,bid,seam,seam-paper,seam-paper:window=2,seam-paper:window=10,seam-paper:start=10
               --episodes-per-task 50
               --ablations lambda-dims,window --ablation-episodes-per-task 20
               --trajectories main "${eval_args[@]}") ;;
  custom)
    out="${out:-$build/eval}" ;;
esac

if [ ! -f "$bundle/manifest.json" ]; then
  echo "eval.sh: no bundle at $bundle (manifest.json missing)" >&2
  exit 1
fi
server_bin="$build/server/service/seam-server"
eval_bin="$build/tools/seam_eval/seam-eval"
if [ ! -x "$server_bin" ] || [ ! -x "$eval_bin" ]; then
  if [ -f "$build/CMakeCache.txt" ]; then
    cmake --build "$build" --target seam-server seam-eval -j "${SEAM_JOBS:-$cores}"
  else
    SEAM_BUILD_DIR="$build" "$root/scripts/build.sh"
  fi
fi

# The camera the bundle was trained with (train_config.json's args.camera; top-view when the
# bundle has no training record), unless the seam-eval flags name one.
camera_args=()
if [[ " ${eval_args[*]} " != *" --camera "* ]] && [ -f "$bundle/train_config.json" ]; then
  camera="$(/usr/bin/python3 -c 'import json,sys; print(json.load(open(sys.argv[1])).get("args", {}).get("camera", "top-view"))' "$bundle/train_config.json")"
  camera_args=(--camera "$camera")
fi

mkdir -p "$out"
port_file="$(mktemp)"
server_log="$out/server.log"
# One request per worker per core: no intra-op pool, single-threaded BLAS (see above).
# Batching off: a batched row matches its solo run only to float rounding, which closed
# loop amplifies; with one request per batch, every episode is reproducible bit for bit.
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
"$server_bin" --model "$bundle" --listen 127.0.0.1:0 --metrics "" --port-file "$port_file" \
  --workers "$workers" --threads 1 --blas-threads 1 --queue 256 --max-batch-size 1 --log-level warn \
  "${server_flags[@]}" >"$server_log" 2>&1 &
server=$!
cleanup() {
  kill -TERM "$server" 2>/dev/null || true
  wait "$server" 2>/dev/null || true
  rm -f "$port_file"
}
trap cleanup EXIT
for _ in $(seq 1 1200); do
  [ -s "$port_file" ] && break
  if ! kill -0 "$server" 2>/dev/null; then
    echo "eval.sh: seam-server failed to start:" >&2
    cat "$server_log" >&2
    exit 1
  fi
  sleep 0.1
done
[ -s "$port_file" ] || { echo "eval.sh: seam-server did not start serving within 120 s" >&2; exit 1; }
target="127.0.0.1:$(cat "$port_file")"

echo "== seam-eval ($mode) against $target, bundle $bundle, $workers workers, $parallel in flight"
# seam-eval's own text tables go to a file; the report below prints the same figures.
"$eval_bin" --target "$target" --parallel "$parallel" --json "$out/eval.json" "${camera_args[@]}" "${eval_args[@]}" \
  >"$out/eval_summary.txt"

echo "== report: $out/eval_report.md"
# The reference ceiling (seam_export.mlp_ceiling), when the output folder holds one.
ceiling_args=()
if [ -f "$out/ceiling.json" ]; then ceiling_args=(--ceiling "$out/ceiling.json"); fi
/usr/bin/python3 "$root/scripts/eval_report.py" "$out/eval.json" --markdown "$out/eval_report.md" \
  --plots "$out" --prefix eval "${ceiling_args[@]}"
if [ "$mode" = "full" ]; then
  # Every episode's actions make tens of MB of JSON: keep them, gzipped, without the
  # per-query timing records no report reads (eval_report.py reads the .gz directly). The
  # file stays out of git (about 9 MB); the report, its tables and plots are committed, and
  # a rerun of this mode reproduces the file episode for episode.
  /usr/bin/python3 "$root/scripts/slim_eval_json.py" "$out/eval.json" "$out/eval.json.gz"
  rm -f "$out/eval.json"
  echo "== wrote $out/eval.json.gz"
fi
