#!/usr/bin/python3
"""This machine's GEMM peak on a bundle's own shapes, and the share of it a timing reaches.

    /usr/bin/python3 scripts/cpu_peak.py BUNDLE [--service SERVICE.json] [--denoise DENOISE.json]
                                         [--json OUT] [--markdown OUT.md]

- FLOPs: the bundle's prefix pass (batch 1, every camera) and one expert step, counted by
  PyTorch's profiler (with_flops: the matmuls, bmm and convolutions, which is where the
  FLOPs are) on the bundle's own TorchScript modules.
- Peak: torch.mm on every distinct weight shape [out, in] of the bundle, at M = the rows it
  meets (the prefix's token count, the horizon), in float32 (OpenBLAS, its threads at the
  core count, OpenMP 1) and bfloat16 (oneDNN on OpenMP threads at the core count, OpenBLAS
  1), the thread settings seam-server uses for each dtype (server/runtime/cpu_settings.h).
  The peak is the best GFLOP/s over those shapes, per dtype.
- Share: with seam-bench JSON, achieved GFLOP/s (FLOPs over the measured time) over the
  peak of the dtype that run used (its cpu_setup.compute_dtype, else the bundle's dtype).
Uses Debian's python3-torch, the same oneDNN and OpenBLAS as LibTorch (only /usr/bin/python3
has torch). Run it in the same session as the timings it shares: machines are noisy.
"""
import argparse
import ctypes
import ctypes.util
import json
import os
import sys
import time

import torch


def set_blas_threads(n):
    for name in ("openblas_set_num_threads", "openblas_set_num_threads64_"):
        for lib in (ctypes.CDLL(None), ctypes.CDLL(ctypes.util.find_library("openblas") or "libopenblas.so.0")):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(n)
                return


def threads_for(dtype, cores):
    if dtype == torch.bfloat16:
        torch.set_num_threads(cores)
        set_blas_threads(1)
    else:
        torch.set_num_threads(1)
        set_blas_threads(cores)


def flops_of(fn):
    with torch.no_grad(), torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU],
                                                 with_flops=True) as prof:
        fn()
    return sum(e.flops for e in prof.events() if e.flops)


def gemm_gflops(m, k, n, dtype, seconds=0.4):
    a = torch.randn(m, k).to(dtype)
    b = torch.randn(k, n).to(dtype)
    for _ in range(2):
        torch.mm(a, b)
    reps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        torch.mm(a, b)
        reps += 1
    return 2.0 * m * k * n * reps / (time.perf_counter() - start) / 1e9


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bundle")
    parser.add_argument("--service", help="seam-bench service --json output")
    parser.add_argument("--denoise", help="seam-bench denoise --json output")
    parser.add_argument("--json")
    parser.add_argument("--markdown")
    args = parser.parse_args(argv)
    cores = os.cpu_count() or 1
    m = json.load(open(os.path.join(args.bundle, "manifest.json")))
    H, D, P, L, hd = m["horizon"], m["action_dim"], m["prefix_len"], m["num_layers"], m["head_dim"]
    expert = torch.jit.load(os.path.join(args.bundle, m["files"]["expert"]["path"])).eval()
    prefix = None
    if m["files"].get("prefix"):
        prefix = torch.jit.load(os.path.join(args.bundle, m["files"]["prefix"]["path"])).eval()

    threads_for(torch.float32, cores)
    K = torch.randn(L, 1, P, hd)
    V = torch.randn(L, 1, P, hd)
    cache_mask = torch.ones(1, P, dtype=torch.bool)
    step = lambda: expert(torch.randn(1, H, D), torch.full((1,), 0.5), K, V, cache_mask)  # noqa: E731
    flops = {"expert_step": flops_of(step)}
    if prefix is not None:
        C, S, T = len(m["cameras"]), m["image_size"], m["max_tokens"]
        obs = (torch.rand(1, C, 3, S, S) * 2 - 1, torch.ones(1, C, dtype=torch.bool),
               torch.zeros(1, T, dtype=torch.int64), torch.ones(1, T, dtype=torch.bool))
        flops["prefix"] = flops_of(lambda: prefix(*obs))

    shapes = set()
    for module in (expert, prefix):
        if module is None:
            continue
        for _, p in module.named_parameters():
            if p.dim() == 2 and min(p.shape) >= 64:
                shapes.add((int(p.shape[1]), int(p.shape[0])))
    rows = sorted({H, P})
    peak = {}
    for name, dtype in (("float32", torch.float32), ("bfloat16", torch.bfloat16)):
        threads_for(dtype, cores)
        best = max((gemm_gflops(r, k, n, dtype), r, k, n) for r in rows for k, n in shapes)
        peak[name] = {"gflops": best[0], "shape_mkn": list(best[1:])}
        print(f"peak {name}: {best[0]:.0f} GFLOP/s at {best[1]}x{best[2]}x{best[3]}")
    print(" ".join(f"{k} {v / 1e9:.1f} GFLOP" for k, v in flops.items()))

    shares = []

    def share(label, seconds, gflop, dtype):
        achieved = gflop / seconds
        row = {"what": label, "compute_dtype": dtype, "ms": seconds * 1e3, "gflop": gflop,
               "achieved_gflops": achieved, "peak_gflops": peak[dtype]["gflops"],
               "share_of_peak": achieved / peak[dtype]["gflops"]}
        shares.append(row)
        print(f"{label} ({dtype}): {row['ms']:.1f} ms, {achieved:.0f} GFLOP/s = {100 * row['share_of_peak']:.0f} % "
              f"of the {dtype} peak")

    def run_dtype(report):
        return (report.get("cpu_setup") or {}).get("compute_dtype") or m["dtype"]

    if args.service:
        s = json.load(open(args.service))
        dtype = run_dtype(s)
        b = s["server_breakdown_ms"]
        if "prefix" in flops:
            share("prefix", b["prefix"] / 1e3, flops["prefix"] / 1e9, dtype)
        steps = m["default_num_steps"]
        share(f"denoise ({steps} steps)", b["denoise"] / 1e3, steps * flops["expert_step"] / 1e9, dtype)
        share("whole request", s["server_total_ms"] / 1e3,
              (flops.get("prefix", 0) + steps * flops["expert_step"]) / 1e9, dtype)
    if args.denoise:
        d = json.load(open(args.denoise))
        base = d["methods"]["baseline"]
        share("expert step", base["ms_per_step"] / 1e3, flops["expert_step"] / 1e9, run_dtype(d))

    out = {"bundle": args.bundle, "config": m["config"], "cores": cores,
           "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE", ""),
           "aten_cpu_capability": os.environ.get("ATEN_CPU_CAPABILITY", ""),
           "flops": flops, "peak": peak, "shares": shares}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
            f.write("\n")
    if args.markdown:
        lines = ["| what | dtype | ms | GFLOP | GFLOP/s | peak GFLOP/s | share of peak |",
                 "| --- | --- | ---: | ---: | ---: | ---: | ---: |"]
        lines += [f"| {r['what']} | {r['compute_dtype']} | {r['ms']:.1f} | {r['gflop']:.1f} | "
                  f"{r['achieved_gflops']:.0f} | {r['peak_gflops']:.0f} | {100 * r['share_of_peak']:.0f} % |"
                  for r in shares]
        with open(args.markdown, "w") as f:
            f.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
