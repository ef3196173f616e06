#!/usr/bin/env bash
# The README's demo command: installs what is missing and builds everything, then
#   scripts/demo.sh
#     runs the main job on the default model, the committed bifurcation policy: seam-server
#     on model_export/bundles/bifurcation, seam-eval closed-loop on the ten simulated tasks
#     (20 episodes each, baseline vs SEAM per request, paired seeds), and prints the paper's
#     main and per-task tables (scripts/eval.sh --quick; plots in build/eval-quick/).
#   scripts/demo.sh --config tiny|pi05-small [seam-demo flags...]
#     the random-weight mechanism demo: exports that bundle if missing, then
#       1. samples chains of chunks in-process and prints the baseline against SEAM
#          (smoothness at chunk boundaries, denoising cost), and
#       2. starts seam-server on the bundle and calls it with the Python example client,
#          baseline and SEAM per request, printing the server's timing breakdown.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SEAM_BUILD_DIR:-$root/build}"
config=""
if [ "${1:-}" = "--config" ]; then config="$2"; shift 2; fi
"$root/scripts/deps.sh"
"$root/scripts/build.sh"
source "$root/scripts/threads.sh"
if [ -z "$config" ]; then
  exec "$root/scripts/eval.sh" --quick "$@"
fi
bundle="$build/models/$config"
if [ ! -f "$bundle/manifest.json" ]; then
  echo "== exporting the $config bundle to $bundle"
  (cd "$root/model_export" && /usr/bin/python3 -m seam_export.export --config "$config" --seed 0 --out "$bundle")
fi

echo "== 1/2 in-process: seam-demo on $bundle"
"$build/tools/seam-demo" --model "$bundle" "$@"

echo "== 2/2 over gRPC: seam-server + the Python example client"
port_file="$(mktemp)"
"$build/server/service/seam-server" --model "$bundle" --listen 127.0.0.1:0 --metrics 127.0.0.1:0 \
  --port-file "$port_file" --log-level warn &
server=$!
trap 'kill -TERM $server 2>/dev/null; wait $server 2>/dev/null; rm -f "$port_file"' EXIT
for _ in $(seq 1 600); do
  [ -s "$port_file" ] && break
  kill -0 $server 2>/dev/null || { echo "seam-server failed to start"; exit 1; }
  sleep 0.1
done
PYTHONPATH="$root/client/python" /usr/bin/python3 -m seam_client --target "127.0.0.1:$(cat "$port_file")" --requests 3
