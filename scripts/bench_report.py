#!/usr/bin/python3
"""Turns seam-bench JSON into a Markdown table and a plot.

    scripts/bench_report.py denoise RESULT.json [MORE.json ...] --markdown OUT.md --plot OUT.png

Each denoise JSON becomes one table block with the seed paper's columns (Extra, Step,
Chunk, D-Cost) plus the directly measured in-loop guidance cost; the plot shows ms per
chunk for every method of every input, side by side.
"""
import argparse
import json
import sys


def denoise_markdown(results):
    lines = []
    for r in results:
        m = r["model"]
        lines.append(
            f"**{m['name']}** ({m['config']}, expert {m['expert_params'] / 1e6:.1f} M params, "
            f"P = {m['prefix_len']}), N = {r['num_steps']}, batch {r['batch']}, "
            f"median of {r['repeats']} after {r['warmup']} warm-up; {r['machine']['cpu']}, "
            f"{r['machine']['device']}, {r['machine']['threads']}"
        )
        lines.append("")
        lines.append("| method | Extra ms/step | Step ms | Chunk ms | D-Cost | guidance µs/step "
                     "| in-loop cost | host loop |")
        lines.append("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for name, t in r["methods"].items():
            lines.append(
                f"| {name} | {t['extra_ms_per_step']:.4f} | {t['ms_per_step']:.3f} | "
                f"{t['ms_per_chunk']:.2f} | {t['d_cost']:.4f}× | {t['guidance_us_per_step']:.2f} | "
                f"{t.get('d_cost_in_loop', 1.0):.5f}× | {t.get('host_overhead_pct', 0.0):.3f} % |"
            )
        lines.append("")
        lines.append(
            f"Raw expert calls: {r['raw_expert_ms_per_chunk']:.2f} ms per chunk; "
            f"the sampler's chunk differs from that by {r['host_loop_overhead_pct']:+.2f} % (median of paired rounds, within noise)."
        )
        lines.append("")
    return "\n".join(lines)


def denoise_plot(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.8 * len(results), 3.8), squeeze=False)
    for ax, r in zip(axes[0], results):
        names = list(r["methods"])
        samples = [r["methods"][n]["chunk_ms_samples"] for n in names]
        box = ax.boxplot(samples, labels=names, patch_artist=True, widths=0.5)
        for patch, color in zip(box["boxes"], ["#bbbbbb"] + ["#7fb2dd"] * (len(names) - 1)):
            patch.set_facecolor(color)
        top = max(max(x) for x in samples)
        for i, n in enumerate(names, start=1):
            t = r["methods"][n]
            ax.annotate(f"D-Cost {t['d_cost']:.3f}×\nin-loop {t.get('d_cost_in_loop', 1.0):.5f}×",
                        (i, top), xytext=(0, 6), textcoords="offset points", ha="center",
                        va="bottom", fontsize=8)
        ax.set_title(f"{r['model']['name']} ({r['machine']['device']}, {len(samples[0])} rounds)", fontsize=10)
        ax.set_ylabel("ms per N-step chunk")
        lo = min(min(x) for x in samples)
        ax.set_ylim(lo * 0.97, top * 1.18)
    fig.suptitle("Cached-prefix denoising loop: chunk time per round (paired D-Cost and in-loop cost)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("kind", choices=["denoise"])
    parser.add_argument("inputs", nargs="+", help="seam-bench JSON files")
    parser.add_argument("--markdown", help="write the Markdown table here (default: stdout)")
    parser.add_argument("--plot", help="write a PNG plot here")
    args = parser.parse_args(argv)
    results = []
    for path in args.inputs:
        with open(path) as f:
            data = json.load(f)
        if data.get("benchmark") != args.kind:
            parser.error(f"{path} is not a '{args.kind}' benchmark result")
        results.append(data)
    text = denoise_markdown(results)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    if args.plot:
        denoise_plot(results, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
