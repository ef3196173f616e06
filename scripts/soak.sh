#!/usr/bin/env bash
# Soak test (docs/testing.md "Soak"; not run in CI): seam-server under sustained overload for a
# bounded time, checking that nothing fails except intended load shedding and that the
# server's memory stays flat.
#   1. starts seam-server on the tiny test bundle (or $SEAM_SOAK_MODEL) with a short queue,
#      so the offered load overflows it and it sheds with RESOURCE_EXHAUSTED;
#   2. warms up for SEAM_SOAK_WARMUP_S seconds at full load (caches, allocator arenas,
#      session table, thread pools);
#   3. runs `seam-bench load` for the soak duration: SEAM_SOAK_ROBOTS stateless robots
#      (previous_tail; every method) plus SEAM_SOAK_SESSION_ROBOTS session robots, each
#      paced at SEAM_SOAK_CONTROL_HZ (a robot waits K/HZ s after any reply, so a refused
#      robot backs off instead of spinning), while sampling the server's VmRSS every
#      SEAM_SOAK_SAMPLE_S seconds;
#   4. writes OUT_DIR/soak.json (settings, RSS samples, requests, status codes, p50/p99)
#      and prints a summary.
# Fails (exit 1) on any status other than OK and RESOURCE_EXHAUSTED, a server that dies,
# or RSS growth above SEAM_SOAK_MAX_RSS_GROWTH_PCT (default 5) from the start of the soak
# window (mean of its first samples) to its end (mean of its last samples).
#   scripts/soak.sh [DURATION_S (default 600)] [OUT_DIR (default build/soak)]
# Environment: SEAM_BUILD_DIR (default build/, must hold seam-server and seam-bench; they
# are built there if missing), SEAM_SOAK_MODEL, SEAM_SOAK_WARMUP_S (60), SEAM_SOAK_ROBOTS
# (24), SEAM_SOAK_SESSION_ROBOTS (8), SEAM_SOAK_CONTROL_HZ (50), SEAM_SOAK_QUEUE (8),
# SEAM_SOAK_DEADLINE_MS (60000), SEAM_SOAK_SAMPLE_S (5), SEAM_SOAK_MAX_RSS_GROWTH_PCT (5).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
duration="${1:-600}"
out="${2:-$build/soak}"
warmup="${SEAM_SOAK_WARMUP_S:-60}"
robots="${SEAM_SOAK_ROBOTS:-24}"
session_robots="${SEAM_SOAK_SESSION_ROBOTS:-8}"
queue="${SEAM_SOAK_QUEUE:-8}"
control_hz="${SEAM_SOAK_CONTROL_HZ:-50}"
deadline_ms="${SEAM_SOAK_DEADLINE_MS:-60000}"
sample_s="${SEAM_SOAK_SAMPLE_S:-5}"
max_growth="${SEAM_SOAK_MAX_RSS_GROWTH_PCT:-5}"
server_bin="$build/server/service/seam-server"
bench_bin="$build/tools/seam-bench"
source "$root/scripts/threads.sh"
mkdir -p "$out"

if [ ! -x "$server_bin" ] || [ ! -x "$bench_bin" ]; then
  "$root/scripts/deps.sh"
  cmake --build "$build" -j "${SEAM_JOBS:-$(nproc)}" --target seam-server seam-bench
fi
model="${SEAM_SOAK_MODEL:-$build/test_data/tiny}"
if [ ! -f "$model/manifest.json" ]; then
  if [ -n "${SEAM_SOAK_MODEL:-}" ]; then echo "soak.sh: no bundle at $model" >&2; exit 2; fi
  (cd "$root/model_export" && /usr/bin/python3 -m seam_export.export --config tiny --seed 0 --out "$model")
fi

server=""
sampler=""
session_load=""
cleanup() {
  for pid in $session_load $sampler; do kill "$pid" 2>/dev/null || true; done
  if [ -n "$server" ]; then kill -TERM "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
}
trap cleanup EXIT

port_file="$out/server.port"
rm -f "$port_file"
"$server_bin" --model "$model" --listen 127.0.0.1:0 --metrics "" --port-file "$port_file" \
  --workers 1 --max-batch-size 8 --queue "$queue" --log-level warn >"$out/server.log" 2>&1 &
server=$!
for _ in $(seq 1 600); do
  [ -s "$port_file" ] && break
  kill -0 "$server" 2>/dev/null || { cat "$out/server.log" >&2; echo "soak.sh: seam-server exited" >&2; exit 1; }
  sleep 0.5
done
[ -s "$port_file" ] || { echo "soak.sh: seam-server did not start" >&2; exit 1; }
target="127.0.0.1:$(cat "$port_file")"
echo "== soak: seam-server pid $server on $target, bundle $model, queue $queue"

# VmRSS of the server, one "<unix seconds> <phase> <kB>" line per sample.
samples="$out/rss_samples.txt"
: >"$samples"
phase_file="$out/phase"
echo warmup >"$phase_file"
(
  while kill -0 "$server" 2>/dev/null; do
    rss="$(awk '/^VmRSS:/ {print $2}' "/proc/$server/status" 2>/dev/null || true)"
    [ -n "$rss" ] && echo "$(date +%s.%N) $(cat "$phase_file") $rss" >>"$samples"
    sleep "$sample_s"
  done
) &
sampler=$!

mix="seam=0.4,baseline=0.2,rtc=0.1,rtc-nojac=0.1,bid=0.2"
load_flags=(--warmup 0 --mix "$mix" --control-hz "$control_hz" --deadline-ms "$deadline_ms")
echo "== soak: warm-up, ${warmup} s at full load"
"$bench_bin" load --target "$target" --concurrency "$((robots + session_robots))" --duration "$warmup" \
  "${load_flags[@]}" --mode tail --seed 1 --quiet --json "$out/warmup.json"

echo "== soak: ${duration} s, $robots tail robots + $session_robots session robots"
echo soak >"$phase_file"
session_json=""
if [ "$session_robots" -gt 0 ]; then
  session_json="$out/load_session.json"
  "$bench_bin" load --target "$target" --concurrency "$session_robots" --duration "$duration" \
    "${load_flags[@]}" --mode session --seed 3 --quiet --json "$session_json" \
    >"$out/load_session.log" 2>&1 &
  session_load=$!
fi
load_status=0
"$bench_bin" load --target "$target" --concurrency "$robots" --duration "$duration" \
  "${load_flags[@]}" --mode tail --seed 2 --json "$out/load_tail.json" || load_status=$?
if [ -n "$session_load" ]; then
  wait "$session_load" || { load_status=1; cat "$out/load_session.log" >&2; }
  session_load=""
fi
echo done >"$phase_file"
server_alive=1
kill -0 "$server" 2>/dev/null || server_alive=0
sleep 1
kill "$sampler" 2>/dev/null || true
wait "$sampler" 2>/dev/null || true
sampler=""

/usr/bin/python3 - "$out" "$samples" "$max_growth" "$server_alive" "$load_status" "$duration" "$warmup" \
  "$robots" "$session_robots" "$queue" "$mix" "$control_hz" "$out/load_tail.json" $session_json <<'PY'
import json, sys
out, samples_path, max_growth = sys.argv[1], sys.argv[2], float(sys.argv[3])
server_alive, load_status = sys.argv[4] == "1", int(sys.argv[5])
duration, warmup, robots, session_robots, queue, mix, control_hz = sys.argv[6:13]
reports = sys.argv[13:]
allowed = {"OK", "RESOURCE_EXHAUSTED"}

samples = []
for line in open(samples_path):
    t, phase, kb = line.split()
    samples.append({"t": float(t), "phase": phase, "rss_kb": int(kb)})
soak = [s["rss_kb"] for s in samples if s["phase"] == "soak"]
# RSS rises and falls with the requests in flight; compare window means, not two points.
edge = max(3, len(soak) // 10)
failures = []
if len(soak) < 2 * edge:
    failures.append(f"only {len(soak)} RSS samples in the soak window; need {2 * edge}")
    start_kb = end_kb = growth = None
else:
    start_kb = sum(soak[:edge]) / edge
    end_kb = sum(soak[-edge:]) / edge
    growth = (end_kb - start_kb) / start_kb * 100.0
    if growth > max_growth:
        failures.append(f"RSS grew {growth:.2f} % (> {max_growth:g} %)")

codes, requests, generators = {}, 0, []
for path in reports:
    try:
        level = json.load(open(path))["levels"][0]
    except (OSError, ValueError, KeyError, IndexError) as e:
        failures.append(f"no load report at {path}: {e}")
        continue
    requests += level["requests"]
    for name, count in level["status_codes"].items():
        codes[name] = codes.get(name, 0) + count
    generators.append({"report": path, "concurrency": level["concurrency"], "requests": level["requests"],
                       "ok": level["ok"], "status_codes": level["status_codes"],
                       "throughput_rps": level["throughput_rps"], "p50_ms": level["p50_ms"],
                       "p99_ms": level["p99_ms"]})
unexpected = {k: v for k, v in codes.items() if k not in allowed}
if unexpected:
    failures.append(f"unexpected status codes {unexpected}")
if not server_alive:
    failures.append("seam-server died during the soak")
if load_status != 0:
    failures.append(f"seam-bench load exited with {load_status}")

summary = {
    "benchmark": "soak",
    "settings": {"duration_s": float(duration), "warmup_s": float(warmup), "tail_robots": int(robots),
                 "session_robots": int(session_robots), "queue": int(queue), "mix": mix,
                 "control_hz": float(control_hz),
                 "max_rss_growth_pct": max_growth},
    "requests": requests,
    "status_codes": codes,
    "generators": generators,
    "rss": {"start_kb": start_kb, "end_kb": end_kb, "growth_pct": growth,
            "window_samples": edge, "peak_kb": max(soak) if soak else None},
    "rss_samples": samples,
    "passed": not failures,
    "failures": failures,
}
json.dump(summary, open(f"{out}/soak.json", "w"), indent=1)
print(f"soak: {requests} requests, status codes {codes}")
for g in generators:
    print(f"soak:   {g['concurrency']} robots ({g['report'].rsplit('/', 1)[-1]}): {g['requests']} requests, "
          f"{g['throughput_rps']:.1f} OK/s, p50 {g['p50_ms']:.1f} ms, p99 {g['p99_ms']:.1f} ms")
if growth is not None:
    print(f"soak: RSS {start_kb / 1024:.1f} MiB after warm-up -> {end_kb / 1024:.1f} MiB at the end "
          f"({growth:+.2f} %, limit {max_growth:g} %), peak {max(soak) / 1024:.1f} MiB")
print(f"soak: wrote {out}/soak.json")
for f in failures:
    print(f"soak: FAILED: {f}")
print("SOAK PASSED" if not failures else "SOAK FAILED")
sys.exit(0 if not failures else 1)
PY
