"""CLI: time a bundle's prefix pass and Euler loop on a device, eager and as a CUDA graph.

Usage (from model_export/):
    python3 -m seam_export.device_bench --bundle DIR --device cuda --batches 1,8 --json OUT
        [--steps 10] [--warmup 3] [--repeats 20]

Contract
- The measurement the C++ DeviceLoopSampler makes, from Python, for machines where the C++
  server cannot be built (a GPU image without gRPC's dev packages): the bundle's own
  TorchScript files, the loop x ← x + dt·v(x, t) with SEAM's correction as the same tensor
  ops (x ← x + 2s·(s·target − weight ⊙ x), M = min(20, H), λ = 0.1, all real dims, a
  constant tail), and on CUDA the N steps captured into one torch.cuda.CUDAGraph after two
  warm-up runs on a side stream, replayed with static buffers.
- Rows per batch size B and method (baseline, seam): prefix_ms (the observation's K/V,
  zero images, every token valid; absent for expert-only bundles, which get random K/V),
  loop_ms eager and loop_graph_ms (CUDA only), chunk_ms = prefix + the faster loop,
  throughput_chunks_per_s = B / chunk. Medians over `repeats` after `warmup` runs, each
  timed with device synchronisation. Also written: the device name, torch version, dtype.
- Prints a table and writes the JSON; exit 2 on bad arguments, 1 if the device is absent.
"""

import os

if __name__ == "__main__":
    from .cli_env import prepare_process

    prepare_process()

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Any, Callable, Dict, List, Optional  # noqa: E402

import torch  # noqa: E402

from .manifest import load_manifest  # noqa: E402


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _median_ms(fn: Callable[[], Any], device: torch.device, warmup: int, repeats: int) -> float:
    for _ in range(warmup):
        fn()
    _sync(device)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        _sync(device)
        times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times)


def _vls_terms(m: Dict[str, Any], batch: int, device: torch.device):
    horizon, dims, real = m["horizon"], m["action_dim"], m["real_action_dim"]
    window, lam = min(20, horizon), 0.1
    weight = torch.zeros(batch, horizon, dims, device=device)
    weight[:, :window, :real] = lam
    prior = torch.full((batch, horizon, dims), 0.3, device=device)
    return weight, weight * prior


def _loop(expert, x0, K, V, mask, times, terms):
    x = x0.clone()
    n = len(times)
    for i, t in enumerate(times):
        t_next = 1.0 - (i + 1) / n
        x = x + expert(x, t, K, V, mask) * (t_next - (1.0 - i / n))
        if terms is not None:
            s = 1.0 - t_next
            weight, target = terms
            x = x + (target * s - weight * x) * (2.0 * s)
    return x


def bench_bundle(bundle: str, device: torch.device, batches: List[int], steps: int, warmup: int,
                 repeats: int, log: Callable[[str], None]) -> Dict[str, Any]:
    m = load_manifest(bundle)
    expert = torch.jit.load(os.path.join(bundle, m["files"]["expert"]["path"]), map_location=device)
    prefix = None
    if m["files"].get("prefix"):
        prefix = torch.jit.load(os.path.join(bundle, m["files"]["prefix"]["path"]), map_location=device)
    rows = []
    for batch in batches:
        cameras, size, tokens = len(m["cameras"]), m["image_size"], m["max_tokens"]
        with torch.inference_mode():
            prefix_ms: Optional[float] = None
            if prefix is not None:
                images = torch.zeros(batch, cameras, 3, size, size, device=device)
                image_mask = torch.ones(batch, cameras, dtype=torch.bool, device=device)
                ids = torch.ones(batch, tokens, dtype=torch.int64, device=device)
                token_mask = torch.ones(batch, tokens, dtype=torch.bool, device=device)
                prefix_ms = _median_ms(lambda: prefix(images, image_mask, ids, token_mask), device, warmup, repeats)
                K, V, mask = prefix(images, image_mask, ids, token_mask)
            else:
                kv = (m["num_layers"], batch, m["prefix_len"], m["head_dim"])
                K, V = torch.randn(kv, device=device), torch.randn(kv, device=device)
                mask = torch.ones(batch, m["prefix_len"], dtype=torch.bool, device=device)
            x0 = torch.randn(batch, m["horizon"], m["action_dim"], device=device)
            times = [torch.full((batch,), 1.0 - i / steps, device=device) for i in range(steps)]
            for method in ("baseline", "seam"):
                terms = _vls_terms(m, batch, device) if method == "seam" else None
                eager_ms = _median_ms(lambda: _loop(expert, x0, K, V, mask, times, terms), device, warmup, repeats)
                graph_ms: Optional[float] = None
                if device.type == "cuda":
                    static_x = x0.clone()
                    side = torch.cuda.Stream(device)
                    side.wait_stream(torch.cuda.current_stream(device))
                    with torch.cuda.stream(side):
                        for _ in range(2):
                            _loop(expert, static_x, K, V, mask, times, terms)
                    torch.cuda.current_stream(device).wait_stream(side)
                    graph = torch.cuda.CUDAGraph()
                    with torch.cuda.graph(graph):
                        static_out = _loop(expert, static_x, K, V, mask, times, terms)

                    def replay():
                        static_x.copy_(x0)
                        graph.replay()
                        return static_out

                    graph_ms = _median_ms(replay, device, warmup, repeats)
                    drift = (replay() - _loop(expert, x0, K, V, mask, times, terms)).abs().max().item()
                    if drift > 1e-2:
                        raise RuntimeError(f"graph replay disagrees with the eager loop by {drift}")
                loop_ms = min(eager_ms, graph_ms) if graph_ms is not None else eager_ms
                chunk_ms = loop_ms + (prefix_ms or 0.0)
                row = {"batch": batch, "method": method, "steps": steps, "prefix_ms": prefix_ms,
                       "loop_ms": eager_ms, "loop_graph_ms": graph_ms, "chunk_ms": chunk_ms,
                       "throughput_chunks_per_s": batch / chunk_ms * 1000.0}
                rows.append(row)
                log(f"{m['name']:>22} B={batch:<3} {method:<8} prefix {prefix_ms or 0:8.2f} ms  loop {eager_ms:8.2f} ms"
                    f"  graph {graph_ms if graph_ms is not None else float('nan'):8.2f} ms  chunk {chunk_ms:8.2f} ms")
    return {"bundle": bundle, "name": m["name"], "dtype": m["dtype"], "rows": rows}


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m seam_export.device_bench", description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", action="append", required=True, help="bundle directory (repeatable)")
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--batches", default="1,8")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", required=True)
    args = parser.parse_args(argv)
    try:
        batches = [int(b) for b in args.batches.split(",")]
        device = torch.device(args.device)
    except (ValueError, RuntimeError) as error:
        print(f"device_bench: {error}", file=sys.stderr)
        return 2
    if device.type == "cuda" and not torch.cuda.is_available():
        print("device_bench: CUDA requested but torch.cuda.is_available() is false", file=sys.stderr)
        return 1
    if device.type == "cpu":
        torch.set_num_threads(max(1, os.cpu_count() or 1))
    out = {"device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
           "torch": torch.__version__, "bundles": []}
    for bundle in args.bundle:
        out["bundles"].append(bench_bundle(bundle, device, batches, args.steps, args.warmup, args.repeats,
                                           lambda line: print(line, flush=True)))
    with open(args.json, "w") as f:
        json.dump(out, f, indent=2)
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
