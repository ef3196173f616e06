#!/usr/bin/python3
"""Turns `seam-bench load` JSON into a Markdown table and a latency-throughput plot.

    scripts/load_report.py RUN.json [MORE.json ...] [--label NAME ...] [--markdown OUT.md]
                           [--plot OUT.png] [--title TEXT] [--logy]

Each input is one run (one server configuration, e.g. batching on or off); its label is the
matching --label (given once per input, in order) or else the file name without .json.
The Markdown has one block per run: a line naming the model, mode, mix and machine, then a
table with a row per concurrency level (throughput, client latency percentiles, errors, the
server's mean breakdown). It is printed and, with --markdown, written.
The plot (--plot) overlays every run: p50 (solid, circles) and p99 (dashed, triangles) client
latency against throughput, one point per concurrency level labelled "c=N".
Runs with Debian's python3 (numpy, matplotlib); nothing else.
"""
import argparse
import json
import os
import sys


def load(path):
    with open(path) as f:
        run = json.load(f)
    if run.get("benchmark") != "load" or "levels" not in run:
        raise ValueError(f"{path}: not a seam-bench load report (no benchmark = load / levels)")
    return run


def default_label(path):
    name = os.path.basename(path)
    return name[:-5] if name.endswith(".json") else name


def codes_text(codes):
    return ", ".join(f"{name} {count}" for name, count in codes.items()) or "-"


def run_caption(label, run):
    s = run.get("settings", {})
    m = run.get("model", {})
    machine = run.get("machine", {})
    mix = ", ".join(f"{k} {v:g}" for k, v in s.get("mix", {}).items())
    if s.get("requests_per_level"):
        per_level = f"{s['requests_per_level']} requests per level"
    else:
        per_level = f"{s.get('duration_s', 0):g} s per level"
    rate = f"{s['control_hz']:g} Hz" if s.get("control_hz") else "as fast as possible"
    return (f"**{label}**: {m.get('name', '?')} ({m.get('config', '?')}), mode {s.get('mode', '?')}, "
            f"mix {mix or '?'}, K = {s.get('execute_steps', '?')}, {rate}, {per_level}, "
            f"{s.get('warmup_per_robot', '?')} warm-up per robot; "
            f"{machine.get('cpu', '?')} ({machine.get('hardware_threads', '?')} threads)")


def markdown_table(run):
    lines = [
        "| concurrency | requests | errors | throughput req/s | mean ms | p50 ms | p90 ms | p95 ms "
        "| p99 ms | max ms | server queue ms | prefix ms | denoise ms | server total ms | batch | status codes |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: "
        "| ---: | ---: | --- |",
    ]
    for level in run["levels"]:
        server = level.get("server_mean_ms", {})
        lines.append(
            f"| {level['concurrency']} | {level['requests']} | {level['errors']} | "
            f"{level['throughput_rps']:.2f} | {level['mean_ms']:.2f} | {level['p50_ms']:.2f} | "
            f"{level['p90_ms']:.2f} | {level['p95_ms']:.2f} | {level['p99_ms']:.2f} | "
            f"{level['max_ms']:.2f} | {server.get('queue', 0.0):.2f} | {server.get('prefix', 0.0):.2f} | "
            f"{server.get('denoise', 0.0):.2f} | {server.get('total', 0.0):.2f} | "
            f"{level.get('mean_batch_size', 0.0):.2f} | {codes_text(level.get('status_codes', {}))} |")
    return "\n".join(lines)


def markdown(labelled_runs):
    blocks = []
    for label, run in labelled_runs:
        blocks.append(run_caption(label, run))
        blocks.append("")
        blocks.append(markdown_table(run))
        blocks.append("")
    return "\n".join(blocks)


def plot(labelled_runs, path, title=None, logy=False):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5.5))
    # Runs of different models can differ by 100x in both axes: log scales keep each visible.
    xs = [lv["throughput_rps"] for _, run in labelled_runs for lv in run["levels"] if lv["throughput_rps"] > 0]
    ys = [lv["p99_ms"] for _, run in labelled_runs for lv in run["levels"] if lv["p50_ms"] > 0]
    logx = bool(xs) and max(xs) / min(xs) > 20
    logy = logy or (bool(ys) and max(ys) / min(ys) > 20)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, run) in enumerate(labelled_runs):
        color = colors[i % len(colors)]
        levels = sorted(run["levels"], key=lambda level: level["concurrency"])
        x = [level["throughput_rps"] for level in levels]
        for key, style, marker in (("p50_ms", "-", "o"), ("p99_ms", "--", "^")):
            y = [level[key] for level in levels]
            ax.plot(x, y, style, marker=marker, color=color, label=f"{label} {key[:3]}")
            for level, xi, yi in zip(levels, x, y):
                ax.annotate(f"c={level['concurrency']}", (xi, yi), textcoords="offset points",
                            xytext=(4, 4), fontsize=7, color=color)
    ax.set_xlabel("throughput (OK requests / s)")
    ax.set_ylabel("client latency (ms)")
    if logy:
        ax.set_yscale("log")
    if logx:
        ax.set_xscale("log")
    ax.set_title(title or "seam-bench load: latency against throughput, one point per concurrency")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", help="seam-bench load --json files")
    parser.add_argument("--label", action="append", default=[],
                        help="label of the run at the same position (default: the file name)")
    parser.add_argument("--markdown", help="also write the Markdown here")
    parser.add_argument("--plot", help="write the p50/p99 latency-throughput plot (PNG) here")
    parser.add_argument("--title", help="plot title")
    parser.add_argument("--logy", action="store_true", help="log-scale latency axis")
    args = parser.parse_args(argv)
    if len(args.label) > len(args.runs):
        parser.error(f"{len(args.label)} --label for {len(args.runs)} runs")
    try:
        runs = [load(path) for path in args.runs]
    except (OSError, ValueError) as e:
        print(f"load_report.py: {e}", file=sys.stderr)
        return 1
    labels = args.label + [default_label(p) for p in args.runs[len(args.label):]]
    labelled = list(zip(labels, runs))
    text = markdown(labelled)
    print(text)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text + "\n")
    if args.plot:
        plot(labelled, args.plot, args.title, args.logy)
        print(f"wrote {args.plot}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
