#!/usr/bin/python3
"""Hot swap under load: requests never fail while seam-server swaps model versions.

Builds a model repository with version 1 of a bundle, starts seam-server --model-repository
on it (--version-policy latest), and runs closed-loop-paced robots that send stateless,
seeded requests (each with the previous reply's unexecuted tail) for --duration seconds.
At --swap-at it stages version 2 and renames it into place, then SIGHUPs the server (the hot
swap to 2); at --remove-old-at it deletes version 1's directory and SIGHUPs again; with
--rollback-at it later removes version 2 and puts version 1 back (the rollback). Every
request's start, latency, status code and answering version are written as JSON, with the
events' times (gzipped); scripts/hot_swap_report.py turns it into a table and a plot.

    scripts/hot_swap_bench.py --server build/server/service/seam-server \\
        --bundle model_export/bundles/bifurcation --out tools/results/bench/repository
Needs Debian's python3-grpcio and numpy (the repository's Python client, client/python).
"""
import argparse
import gzip
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "client", "python"))

import numpy as np  # noqa: E402
import grpc  # noqa: E402
import seam_client  # noqa: E402


def stage_version(repo, bundle, version):
    """Copies the bundle to a dot-name (never read) and renames it into place."""
    staged = os.path.join(repo, "m", f".{version}")
    shutil.copytree(bundle, staged)
    os.rename(staged, os.path.join(repo, "m", str(version)))


def robot(client, meta, index, stop, records, lock, t0, execute):
    rng = np.random.default_rng(1000 + index)
    observation = seam_client.random_observation(meta, rng)
    tail = None
    step = 0
    while not stop.is_set():
        start = time.monotonic()
        code, version = "OK", 0
        try:
            result = client.infer(seed=index * 1_000_000 + step, previous_tail=tail, method="seam", **observation)
            version = result.response.model_version
            tail = result.actions[execute:]
        except grpc.RpcError as err:
            code = err.code().name
        latency_ms = (time.monotonic() - start) * 1e3
        with lock:
            records.append({"t": round(start - t0, 4), "latency_ms": round(latency_ms, 3), "code": code,
                            "version": version, "robot": index})
        step += 1


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--server", required=True)
    parser.add_argument("--bundle", required=True)
    parser.add_argument("--robots", type=int, default=8)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--swap-at", type=float, default=20.0)
    parser.add_argument("--remove-old-at", type=float, default=25.0)
    parser.add_argument("--rollback-at", type=float, default=0.0, help="0 = no rollback")
    parser.add_argument("--name", default="", help="suffix of the output file (default: the bundle's name)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    work = tempfile.mkdtemp(prefix="seam_hot_swap_")
    repo = os.path.join(work, "repo")
    os.makedirs(os.path.join(repo, "m"))
    stage_version(repo, args.bundle, 1)
    port_file = os.path.join(work, "port")
    log_path = os.path.join(work, "server.log")
    command = [args.server, "--model-repository", repo, "--version-policy", "latest", "--repository-poll-s", "0",
               "--listen", "127.0.0.1:0", "--metrics", "", "--port-file", port_file, "--workers", str(args.workers)]
    log = open(log_path, "w")
    server = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    try:
        while not os.path.exists(port_file):
            if server.poll() is not None:
                raise SystemExit(f"seam-server exited {server.returncode}; see {log_path}")
            time.sleep(0.1)
        with open(port_file) as f:
            target = f"127.0.0.1:{f.read().strip()}"
        # No client-side retries: a failed request must show as failed, not be hidden.
        client = seam_client.PolicyClient(target, deadline_s=30.0, max_retries=0)
        meta = client.metadata()
        execute = meta.default_execute_steps or 10
        stop = threading.Event()
        records, lock = [], threading.Lock()
        events = []
        t0 = time.monotonic()
        threads = [threading.Thread(target=robot, args=(client, meta, i, stop, records, lock, t0, execute))
                   for i in range(args.robots)]
        for t in threads:
            t.start()
        swapped = removed = rolled_back = False
        while (now := time.monotonic() - t0) < args.duration:
            if not swapped and now >= args.swap_at:
                stage_version(repo, args.bundle, 2)
                server.send_signal(signal.SIGHUP)
                events.append({"t": round(time.monotonic() - t0, 4), "event": "version 2 copied in, SIGHUP"})
                swapped = True
            if not removed and now >= args.remove_old_at:
                shutil.rmtree(os.path.join(repo, "m", "1"))
                server.send_signal(signal.SIGHUP)
                events.append({"t": round(time.monotonic() - t0, 4), "event": "version 1 removed, SIGHUP"})
                removed = True
            if args.rollback_at > 0 and not rolled_back and now >= args.rollback_at:
                stage_version(repo, args.bundle, 1)
                shutil.rmtree(os.path.join(repo, "m", "2"))
                server.send_signal(signal.SIGHUP)
                events.append({"t": round(time.monotonic() - t0, 4), "event": "rollback: version 2 removed, 1 back"})
                rolled_back = True
            with lock:
                done = len(records)
            left = args.duration - now
            print(f"\r{now:5.1f}/{args.duration:.0f} s  {done} requests  ETA {left:4.0f} s", end="", file=sys.stderr)
            time.sleep(0.5)
        print(file=sys.stderr)
        stop.set()
        for t in threads:
            t.join()
        client.close()
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
        log.close()
    with open(log_path) as f:
        server_log = [line.rstrip() for line in f if "version" in line and "model 'm'" in line]
    shutil.rmtree(work, ignore_errors=True)
    result = {
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                    "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE", "")},
        "settings": {"bundle": args.bundle, "robots": args.robots, "duration_s": args.duration,
                     "swap_at_s": args.swap_at, "remove_old_at_s": args.remove_old_at,
                     "rollback_at_s": args.rollback_at, "workers": args.workers,
                     "policy": "latest", "method": "seam", "mode": "tail"},
        "events": events, "server_log": server_log, "requests": sorted(records, key=lambda r: r["t"]),
    }
    os.makedirs(args.out, exist_ok=True)
    name = args.name or os.path.basename(os.path.normpath(args.bundle))
    # Every request is a record: compact and gzipped (~5000 requests per 30 s run).
    path = os.path.join(args.out, f"hot_swap_{name}.json.gz")
    with gzip.open(path, "wt") as f:
        json.dump(result, f, separators=(",", ":"))
    failed = sum(1 for r in records if r["code"] != "OK")
    print(f"{len(records)} requests, {failed} failed; wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
