#!/usr/bin/env bash
# Vectorized environments over openpi, measured: one seam-server per bundle with
# --openpi-listen, then seam-bench load in one run per transport:
#   grpc        gRPC robots at concurrency 1 and 8
#   openpi      openpi connections of one row each, 1 and 8 connections
#   openpi-b8   one openpi connection sending {"batch": [...]} frames of 8 rows
# and a summary of the target (one connection with batches of 8 against gRPC at
# concurrency 8, and its p99 against a single row's).
#
#   scripts/bench_openpi_batch.sh [OUT_DIR] (default tools/results/bench/openpi_batch)
#
# Bundles: the committed bifurcation policy (float32), and pi05-small exported to
# $SEAM_BUILD_DIR/models/pi05-small (exported if missing) served in bfloat16. Environment:
# SEAM_BUILD_DIR (default build/), SEAM_BENCH_DURATION (seconds per level, default 10).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
out="${1:-$root/tools/results/bench/openpi_batch}"
duration="${SEAM_BENCH_DURATION:-10}"
server_bin="$build/server/service/seam-server"
bench_bin="$build/tools/seam-bench"
for bin in "$server_bin" "$bench_bin"; do
  [ -x "$bin" ] || { echo "bench_openpi_batch.sh: $bin missing (scripts/build.sh)" >&2; exit 1; }
done
small="$build/models/pi05-small"
if [ ! -f "$small/manifest.json" ]; then
  (cd "$root/model_export" && /usr/bin/python3 -m seam_export.export --config pi05-small --seed 0 --out "$small")
fi
mkdir -p "$out"

bench_one() {  # bench_one NAME BUNDLE [server flags...]
  local name="$1" bundle="$2"
  shift 2
  local port_file openpi_port_file log="$out/$name.server.log"
  port_file="$(mktemp)"
  openpi_port=$((20000 + RANDOM % 20000))
  "$server_bin" --model "$bundle" --listen 127.0.0.1:0 --port-file "$port_file" --metrics "" \
    --openpi-listen "127.0.0.1:$openpi_port" --max-batch-size 8 --log-level warn "$@" >"$log" 2>&1 &
  local server=$!
  for _ in $(seq 1 1200); do
    [ -s "$port_file" ] && break
    kill -0 "$server" 2>/dev/null || { cat "$log" >&2; exit 1; }
    sleep 0.1
  done
  local target="127.0.0.1:$(cat "$port_file")"
  echo "== $name: gRPC $target, openpi 127.0.0.1:$openpi_port"
  "$bench_bin" load --target "$target" --concurrency 1,8 --duration "$duration" --quiet \
    --json "$out/${name}_grpc.json"
  "$bench_bin" load --target "$target" --protocol openpi --openpi-target "127.0.0.1:$openpi_port" \
    --concurrency 1,8 --duration "$duration" --quiet --json "$out/${name}_openpi.json"
  "$bench_bin" load --target "$target" --protocol openpi --openpi-target "127.0.0.1:$openpi_port" \
    --openpi-batch 8 --concurrency 1 --duration "$duration" --quiet --json "$out/${name}_openpi_b8.json"
  kill -TERM "$server"
  wait "$server" || true
  rm -f "$port_file"
}

bench_one bifurcation "$root/model_export/bundles/bifurcation"
bench_one pi05-small-bf16 "$small" --compute-dtype bfloat16

/usr/bin/python3 - "$out" <<'EOF'
import json, os, sys
out = sys.argv[1]
rows, summary = [], {}
for name in ("bifurcation", "pi05-small-bf16"):
    runs = {t: json.load(open(os.path.join(out, f"{name}_{t}.json"))) for t in ("grpc", "openpi", "openpi_b8")}
    def level(t, c):
        return next(l for l in runs[t]["levels"] if l["concurrency"] == c)
    for label, t, c in (("gRPC c=1", "grpc", 1), ("gRPC c=8", "grpc", 8), ("openpi 1 row, 1 connection", "openpi", 1),
                        ("openpi 1 row each, 8 connections", "openpi", 8), ("openpi batches of 8, 1 connection", "openpi_b8", 1)):
        l = level(t, c)
        rows.append((name, label, l["throughput_rps"], l["p50_ms"], l["p99_ms"],
                     l.get("mean_batch_size")))
    b8, g8, single = level("openpi_b8", 1), level("grpc", 8), level("openpi", 1)
    summary[name] = {
        "b8_over_grpc8_throughput": b8["throughput_rps"] / g8["throughput_rps"],
        "b8_p99_over_single_row_p99": b8["p99_ms"] / single["p99_ms"],
    }
    summary[name]["throughput_target_met"] = summary[name]["b8_over_grpc8_throughput"] >= 0.9
    summary[name]["p99_target_met"] = summary[name]["b8_p99_over_single_row_p99"] < 1.5
lines = ["| bundle | transport | rows/s | p50 ms | p99 ms | mean model batch |", "| --- | --- | ---: | ---: | ---: | ---: |"]
for name, label, rps, p50, p99, batch in rows:
    lines.append(f"| {name} | {label} | {rps:.1f} | {p50:.2f} | {p99:.2f} | {'–' if batch is None else f'{batch:.2f}'} |")
lines += ["", "| bundle | batches of 8 / gRPC c=8 throughput (target ≥ 0.9) | batch p99 / single-row p99 (target < 1.5) |",
          "| --- | ---: | ---: |"]
for name, s in summary.items():
    lines.append(f"| {name} | {s['b8_over_grpc8_throughput']:.2f} {'met' if s['throughput_target_met'] else 'not met'} | "
                 f"{s['b8_p99_over_single_row_p99']:.2f} {'met' if s['p99_target_met'] else 'not met'} |")
text = "\n".join(lines) + "\n"
open(os.path.join(out, "openpi_batch.md"), "w").write(text)
json.dump(summary, open(os.path.join(out, "openpi_batch_summary.json"), "w"), indent=1)
print(text)
EOF
