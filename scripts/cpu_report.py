#!/usr/bin/python3
"""Markdown tables from scripts/bench_cpu.sh's JSON (docs/performance.md, "CPU settings").

    /usr/bin/python3 scripts/cpu_report.py DIR [--markdown OUT.md]

Reads DIR/service_*.json, denoise_pi05_*.json, accuracy_pi05-small.json,
bifurcation_bf16_vs_fp32.json and peak_*.json;
prints (and writes) one table per figure, with each row's speed-up over the "before"
float32 row of its table. Standard library only.
"""
import argparse
import glob
import json
import os
import sys

LABELS = {
    "fp32_before": "float32, settings before issue 23",
    "fp32_now": "float32, now",
    "bf16_before": "bfloat16 export, settings before issue 23",
    "bf16_now": "bfloat16 (float32 bundle, --compute-dtype bfloat16), now",
}


def setup(j):
    c = j.get("cpu_setup", {})
    return (f"{c.get('aten_cpu_capability', '?').split(' ')[0]}, OpenMP {c.get('intra_op_threads', '?')}, "
            f"OpenBLAS {c.get('blas_threads', '?')}, "
            f"{'heap keeps freed' if 'stay in the heap' in c.get('allocator', '') else 'glibc defaults'}")


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir")
    parser.add_argument("--markdown")
    args = parser.parse_args(argv)
    lines = []

    services = {os.path.basename(p)[len("service_"):-5]: json.load(open(p))
                for p in sorted(glob.glob(os.path.join(args.dir, "service_*.json")))}
    if services:
        base = services.get("fp32_before", next(iter(services.values())))["server_total_ms"]
        lines += ["pi05-small, one whole request (three 224x224 images, prefix + 10 Euler steps, SEAM, batch 1):", "",
                  "| setting | CPU setup | server total ms | prefix ms | denoise ms | speed-up |",
                  "| --- | --- | ---: | ---: | ---: | ---: |"]
        for key in ("fp32_before", "fp32_now", "bf16_before", "bf16_now"):
            if key not in services:
                continue
            j = services[key]
            b = j["server_breakdown_ms"]
            lines.append(f"| {LABELS[key]} | {setup(j)} | {j['server_total_ms']:.0f} | {b['prefix']:.0f} | "
                         f"{b['denoise']:.0f} | {base / j['server_total_ms']:.2f}x |")
        lines.append("")

    denoise = {os.path.basename(p)[len("denoise_pi05_"):-5]: json.load(open(p))
               for p in sorted(glob.glob(os.path.join(args.dir, "denoise_pi05_*.json")))}
    if denoise:
        step = lambda j: j["methods"]["baseline"]["ms_per_step"]  # noqa: E731
        base = step(denoise.get("fp32_before", next(iter(denoise.values()))))
        lines += ["The full pi05 action expert, one Euler step (batch 1, synthetic prefix cache):", "",
                  "| setting | CPU setup | ms per step | speed-up |", "| --- | --- | ---: | ---: |"]
        for key in ("fp32_before", "fp32_now", "bf16_now"):
            if key in denoise:
                j = denoise[key]
                lines.append(f"| {LABELS[key]} | {setup(j)} | {step(j):.1f} | {base / step(j):.2f}x |")
        lines.append("")

    accuracy = os.path.join(args.dir, "accuracy_pi05-small.json")
    if os.path.exists(accuracy):
        w = json.load(open(accuracy))["worst"]
        lines += ["bfloat16 against float32, pi05-small (random weights), worst of 3 seeds:", "",
                  "| K rel. error | V rel. error | chunk: max error / max value | chunk: norm ratio |",
                  "| ---: | ---: | ---: | ---: |",
                  f"| {w['k_rel']:.2e} | {w['v_rel']:.2e} | {w['chunk_rel_max']:.2e} | {w['chunk_rel_norm']:.2e} |", ""]

    closed = os.path.join(args.dir, "bifurcation_bf16_vs_fp32.json")
    if os.path.exists(closed):
        rows = json.load(open(closed))["methods"]
        lines += ["The bifurcation policy closed loop, float32 against bfloat16 (same episodes, 20 per task):", "",
                  "| method | pairs | success fp32 | success bf16 | only fp32 succeeded | only bf16 succeeded | "
                  "BJ fp32 (x1e-2) | BJ bf16 (x1e-2) |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for method, r in rows.items():
            lines.append(f"| {method} | {r['pairs']} | {r['success_pct_fp32']:.1f} % | {r['success_pct_fast']:.1f} % | "
                         f"{r['only_fp32_succeeded']} | {r['only_fast_succeeded']} | {100 * r['BJ_fp32']:.3f} | "
                         f"{100 * r['BJ_fast']:.3f} |")
        lines.append("")

    peaks = [json.load(open(p)) for p in sorted(glob.glob(os.path.join(args.dir, "peak_*.json")))]
    if peaks:
        lines += ["Share of this machine's GEMM peak (scripts/cpu_peak.py, the bundle's own weight shapes):", "",
                  "| model | what | dtype | ms | GFLOP | GFLOP/s | peak GFLOP/s | share |",
                  "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |"]
        for p in peaks:
            for r in p["shares"]:
                lines.append(f"| {p['config']} | {r['what']} | {r['compute_dtype']} | {r['ms']:.1f} | {r['gflop']:.1f} | "
                             f"{r['achieved_gflops']:.0f} | {r['peak_gflops']:.0f} | {100 * r['share_of_peak']:.0f} % |")
        lines.append("")
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
