#!/usr/bin/env bash
# Reproduces the throughput table of docs/batching.md: for each model, seam-server with dynamic
# batching on (--max-batch-size 8) and off (1), swept by `seam-bench load` at concurrency
# 1 and 8 (tail mode, half SEAM and half baseline), then the Markdown tables and the
# latency-throughput plot. ~15 minutes on 2 cores; run it on an idle machine.
#   scripts/bench_load.sh [OUT_DIR] (default tools/results/bench)
# Environment: SEAM_LOAD_MODELS (default "bifurcation pi05-small"), SEAM_LOAD_CONCURRENCY
# (default 1,8), SEAM_LOAD_WORKERS (default 1).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
out="${1:-$root/tools/results/bench}"
models="${SEAM_LOAD_MODELS:-bifurcation pi05-small}"
concurrency="${SEAM_LOAD_CONCURRENCY:-1,8}"
workers="${SEAM_LOAD_WORKERS:-1}"
"$root/scripts/deps.sh"
"$root/scripts/build.sh"
source "$root/scripts/threads.sh"
mkdir -p "$out" "$build/models"

model_dir() {
  case "$1" in
    bifurcation) echo "$root/model_export/bundles/bifurcation" ;;
    pi05-small)
      if [ ! -f "$build/models/pi05-small/manifest.json" ]; then
        (cd "$root/model_export" && /usr/bin/python3 -m seam_export.export --config pi05-small --seed 0 \
          --out "$build/models/pi05-small")
      fi
      echo "$build/models/pi05-small" ;;
    *) echo "bench_load.sh: unknown model '$1'" >&2; exit 2 ;;
  esac
}
# Per level: pi05-small takes ~2.7 s a request here, so it gets longer windows.
level_flags() {
  case "$1" in
    pi05-small) echo "--duration 60 --warmup 1 --deadline-ms 300000" ;;
    *) echo "--duration 20 --warmup 3" ;;
  esac
}

server=""
cleanup() { [ -n "$server" ] && kill -TERM "$server" 2>/dev/null && wait "$server" 2>/dev/null || true; }
trap cleanup EXIT

runs=()
for model in $models; do
  dir="$(model_dir "$model")"
  for batch in 8 1; do
    label="${model}_batch${batch}"
    port_file="$(mktemp)"
    "$build/server/service/seam-server" --model "$dir" --listen 127.0.0.1:0 --metrics "" \
      --port-file "$port_file" --workers "$workers" --max-batch-size "$batch" --queue 256 \
      --log-level warn >"$out/load_${label}.server.log" 2>&1 &
    server=$!
    for _ in $(seq 1 600); do
      [ -s "$port_file" ] && break
      kill -0 "$server" 2>/dev/null || { cat "$out/load_${label}.server.log" >&2; exit 1; }
      sleep 0.5
    done
    [ -s "$port_file" ] || { echo "bench_load.sh: seam-server did not start" >&2; exit 1; }
    echo "== $label (port $(cat "$port_file"))"
    # shellcheck disable=SC2046
    "$build/tools/seam-bench" load --target "127.0.0.1:$(cat "$port_file")" \
      --concurrency "$concurrency" $(level_flags "$model") --mode tail --mix seam=0.5,baseline=0.5 \
      --json "$out/load_cpu_${label}.json"
    kill -TERM "$server"; wait "$server" 2>/dev/null || true; server=""
    rm -f "$port_file" "$out/load_${label}.server.log"
    runs+=("$out/load_cpu_${label}.json")
  done
done
labels=()
for r in "${runs[@]}"; do
  name="$(basename "$r" .json)"; name="${name#load_cpu_}"
  labels+=(--label "${name/_batch8/, batching on (8)}")
  labels[-1]="${labels[-1]/_batch1/, batching off}"
done
/usr/bin/python3 "$root/scripts/load_report.py" "${runs[@]}" "${labels[@]}" \
  --markdown "$out/load_cpu.md" --plot "$out/load_cpu.png"
echo "wrote $out/load_cpu.md and .png"
