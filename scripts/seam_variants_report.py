#!/usr/bin/python3
"""SEAM's settings beyond the paper, side by side on several geometries: the frontier of success
kept against smoothing gained, the choice of the recommended setting on development seeds, and
the goal check on the reported seeds.

    scripts/seam_variants_report.py --run H30=eval_h30.json.gz --run H50=eval_h50.json.gz
        [--dev-run H30=dev_h30.json.gz --dev-run H50=dev_h50.json.gz]
        [--json OUT.json] [--markdown OUT.md] [--plot OUT.png]

Contract
- Each run is a seam-eval JSON (.json or .json.gz) with a "baseline" row; every SEAM row of it
  (kind "seam") is a setting. Rows pair with the baseline on (task, episode)
  (paired_stats.paired_success: the difference in points and its task-stratified bootstrap
  95 % interval). BJ and CD changes are against the baseline's figures of the same run (every
  row runs the same episodes, so they compare like with like); D-Cost is seam-eval's
  (denoising time per query over the baseline's).
- A setting meets the goal on a run when its paired Δ success ≥ −1 point, the interval's lower
  end ≥ −3, BJ and CD both fall by ≥ 45 %, and D-Cost ≤ 1.01.
- Selection, with --dev-run: among the settings present in every development run, those whose
  Δ success ≥ −1 point on each; of them, the one with the largest worst-case (over the
  geometries) BJ cut. The reported runs never enter the choice. Without --dev-run nothing is
  selected.
- The JSON holds every row's figures per run, the selection and the goal check; the Markdown has
  one table per run, one side-by-side table for the settings all runs share, and the selection.
  The plot is BJ change against Δ success with its interval, one marker per geometry and one
  colour per family (paper, flat window, rows, exp / linear / cosine taper, gate, schedule),
  on the reported runs, or on the development runs when no reported run is given (the
  tables and the plot say which seeds they show).
Runs with Debian's python3 (numpy, matplotlib).
"""
import argparse
import gzip
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import paired_stats  # noqa: E402

GOAL = {"diff_pts": -1.0, "ci_low": -3.0, "bj_cut_pct": 45.0, "cd_cut_pct": 45.0, "d_cost": 1.01}
BASE = "baseline"


def load(path):
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        return json.load(f)


def labelled(pairs, flag):
    out = []
    for item in pairs or []:
        if "=" not in item:
            sys.exit(f"seam_variants_report.py: {flag} wants LABEL=PATH, got '{item}'")
        label, path = item.split("=", 1)
        out.append((label, path))
    return out


def family(eff):
    """The kind of setting, from its effective parameters."""
    if eff.get("gate", 0.0):
        return "gate"
    if eff.get("schedule", "linear") != "linear":
        return "schedule"
    if eff.get("profile", "flat") != "flat":
        return f"{eff['profile']} taper"
    if eff.get("start", 0):
        return "rows"
    if eff.get("lambda") == 0.1 and eff.get("window") == 20 and eff.get("dims", "all") == "all":
        return "paper"
    return "flat window"


def describe(eff):
    parts = [f"λ {eff.get('lambda', 0):g}"]
    start = eff.get("start", 0)
    parts.append(f"rows {start + 1}–{eff.get('window')}" if start else f"M {eff.get('window')}")
    if eff.get("profile", "flat") != "flat":
        parts.append(f"{eff['profile']} τ {eff.get('taper', 0):g}")
    if eff.get("schedule", "linear") != "linear":
        late = f" {eff.get('late')}" if eff.get("schedule") == "late" else ""
        parts.append(f"{eff['schedule']}{late}")
    if eff.get("gate", 0.0):
        parts.append(f"gate {eff['gate']:g}")
    if eff.get("dims", "all") != "all":
        parts.append(f"dims {eff['dims']}")
    return ", ".join(parts)


def row_stats(run):
    base = run["methods"].get(BASE)
    if base is None:
        sys.exit("seam_variants_report.py: a run has no 'baseline' row")
    rows = {}
    for key, m in run["methods"].items():
        if m.get("kind") != "seam":
            continue
        eff = m.get("effective", {})
        stats = paired_stats.paired_success(run, key, BASE)
        bj = 100.0 * (m["BJ"] - base["BJ"]) / base["BJ"] if base["BJ"] else None
        cd = 100.0 * (m["CD"] - base["CD"]) / base["CD"] if base["CD"] else None
        d_cost = m.get("timing", {}).get("d_cost")
        goal = (stats["diff_pts"] is not None and stats["diff_pts"] >= GOAL["diff_pts"]
                and stats["ci95"][0] >= GOAL["ci_low"] and bj is not None and bj <= -GOAL["bj_cut_pct"]
                and cd is not None and cd <= -GOAL["cd_cut_pct"] and d_cost is not None and d_cost <= GOAL["d_cost"])
        rows[key] = {"setting": describe(eff), "family": family(eff), "effective": eff,
                     "success_pct": m["success_pct"], "baseline_success_pct": base["success_pct"],
                     "diff_pts": stats["diff_pts"], "ci95": stats["ci95"], "mcnemar_p": stats["mcnemar_p"],
                     "pairs": stats["pairs"], "BJ": m["BJ"], "CD": m["CD"], "bj_change_pct": bj,
                     "cd_change_pct": cd, "d_cost": d_cost, "meets_goal": bool(goal)}
    return {"baseline": {"success_pct": base["success_pct"], "BJ": base["BJ"], "CD": base["CD"],
                         "episodes": base["episodes"]},
            "horizon": run["model"].get("horizon") if isinstance(run.get("model"), dict) else None,
            "seed": run.get("settings", {}).get("seed"), "rows": rows}


def select(dev):
    if not dev:
        return None
    common = set.intersection(*[set(r["rows"]) for r in dev.values()])
    eligible = []
    for key in common:
        per = [r["rows"][key] for r in dev.values()]
        if all(p["diff_pts"] is not None and p["diff_pts"] >= GOAL["diff_pts"] for p in per):
            worst_bj = max(p["bj_change_pct"] for p in per)
            worst_cd = max(p["cd_change_pct"] for p in per)
            eligible.append((worst_bj, worst_cd, key))
    eligible.sort()
    if not eligible:
        return {"key": None, "reason": "no setting kept success within 1 point on every development run"}
    worst_bj, worst_cd, key = eligible[0]
    return {"key": key, "worst_dev_bj_change_pct": worst_bj, "worst_dev_cd_change_pct": worst_cd,
            "eligible": len(eligible), "candidates": len(common),
            "rule": "Δ success ≥ −1 point on every development run; then the largest worst-case BJ cut"}


def pct(v, digits=0):
    return "–" if v is None else f"{v:+.{digits}f} %"


def interval(r):
    if r["diff_pts"] is None:
        return "–"
    return f"{r['diff_pts']:+.1f} [{r['ci95'][0]:+.1f}, {r['ci95'][1]:+.1f}]"


def markdown(report):
    out = []
    sel = report.get("selection") or {}
    chosen = sel.get("key")
    tables = [(f"{label}, reported seeds", run) for label, run in report["runs"].items()]
    tables += [(f"{label}, development seeds", run) for label, run in report["dev_runs"].items()]
    for label, run in tables:
        b = run["baseline"]
        out += [f"### {label}: every SEAM setting against the baseline",
                "",
                f"Baseline {b['success_pct']:.1f} % success over {b['episodes']} episodes, BJ {b['BJ']:.3e}, "
                f"CD {b['CD']:.3e}; seed {run['seed']}. Goal: Δ ≥ {GOAL['diff_pts']:g} pt, interval ≥ "
                f"{GOAL['ci_low']:g}, BJ and CD ≤ −{GOAL['bj_cut_pct']:g} %, D-Cost ≤ {GOAL['d_cost']:g}×.",
                "",
                "| setting | family | success | Δ success (95 % CI) | BJ | CD | D-Cost | goal |",
                "| --- | --- | ---: | --- | ---: | ---: | ---: | :---: |"]
        ordered = sorted(run["rows"].items(), key=lambda kv: (kv[1]["family"], kv[1]["bj_change_pct"] or 0))
        for key, r in ordered:
            name = f"**{r['setting']}** (recommended)" if key == chosen else r["setting"]
            dc = "–" if r["d_cost"] is None else f"{r['d_cost']:.3f}×"
            out.append(f"| {name} | {r['family']} | {r['success_pct']:.1f} % | {interval(r)} | "
                       f"{pct(r['bj_change_pct'])} | {pct(r['cd_change_pct'])} | {dc} | "
                       f"{'yes' if r['meets_goal'] else ''} |")
        out.append("")
    side = report["runs"] if report["runs"] else report["dev_runs"]
    labels = list(side)
    if len(labels) > 1:
        shared = set.intersection(*[set(r["rows"]) for r in side.values()])
        first = side[labels[0]]["rows"]
        seeds = "reported" if report["runs"] else "development"
        out += [f"### The same settings on each geometry ({seeds} seeds)", "",
                "| setting | " + " | ".join(f"{lab} Δ success | {lab} BJ | {lab} CD" for lab in labels) + " |",
                "| --- |" + " --- | ---: | ---: |" * len(labels)]
        for key in sorted(shared, key=lambda k: (first[k]["family"], first[k]["setting"])):
            cells = []
            for lab in labels:
                r = side[lab]["rows"][key]
                cells.append(f"{interval(r)} | {pct(r['bj_change_pct'])} | {pct(r['cd_change_pct'])}")
            name = f"**{first[key]['setting']}**" if key == chosen else first[key]["setting"]
            out.append(f"| {name} | " + " | ".join(cells) + " |")
        out.append("")
    if sel:
        if chosen:
            out.append(f"**Selection** on the development seeds ({sel['rule']}): `{chosen}`, "
                       f"{sel['eligible']} of {sel['candidates']} settings eligible; its worst development "
                       f"BJ change {sel['worst_dev_bj_change_pct']:+.0f} %, CD {sel['worst_dev_cd_change_pct']:+.0f} %.")
        else:
            out.append(f"**Selection:** none ({sel['reason']}).")
        out.append("")
    return "\n".join(out)


def plot(report, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"paper": "tab:red", "flat window": "tab:gray", "rows": "tab:brown", "exp taper": "tab:blue",
               "linear taper": "tab:cyan", "cosine taper": "tab:purple", "gate": "tab:green",
               "schedule": "tab:orange"}
    markers = ["o", "s", "^", "D"]
    fig, ax = plt.subplots(figsize=(8.0, 5.2))
    ax.axhspan(GOAL["diff_pts"], 100, color="tab:green", alpha=0.05)
    ax.axhline(GOAL["diff_pts"], color="tab:green", lw=0.8, ls="--")
    ax.axvline(-GOAL["bj_cut_pct"], color="tab:green", lw=0.8, ls="--")
    seen = set()
    chosen = (report.get("selection") or {}).get("key")
    tops = [GOAL["diff_pts"]]
    side = report["runs"] if report["runs"] else report["dev_runs"]
    for i, (label, run) in enumerate(side.items()):
        for key, r in run["rows"].items():
            if r["diff_pts"] is None or r["bj_change_pct"] is None:
                continue
            fam = r["family"]
            legend = f"{fam}" if fam not in seen else None
            seen.add(fam)
            ax.errorbar([r["bj_change_pct"]], [r["diff_pts"]],
                        yerr=[[r["diff_pts"] - r["ci95"][0]], [r["ci95"][1] - r["diff_pts"]]],
                        fmt=markers[i % len(markers)], color=colours.get(fam, "black"), ms=7 if key == chosen else 4,
                        mec="black" if key == chosen else None, capsize=2, lw=0.6, alpha=0.85, label=legend)
            tops.append(r["ci95"][1])
            if key == chosen or fam == "paper":
                ax.annotate(f"{label}: {'recommended' if key == chosen else 'paper'}",
                            (r["bj_change_pct"], r["diff_pts"]), xytext=(4, 3), textcoords="offset points",
                            fontsize=7)
    for i, label in enumerate(side):
        ax.plot([], [], markers[i % len(markers)], color="black", label=f"{label} (marker)")
    ax.set_xlabel("BJ change against the baseline (%)")
    ax.set_ylabel("Δ success against the baseline (points, paired 95 % CI)")
    seeds = "reported" if report["runs"] else "development"
    ax.set_title(f"SEAM settings ({seeds} seeds): keep success (above the line), cut BJ (left of it)",
                 fontsize=10)
    ax.set_ylim(top=max(tops) + 2)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", action="append", help="LABEL=seam-eval JSON (reported seeds)")
    parser.add_argument("--dev-run", action="append", help="LABEL=seam-eval JSON on development seeds")
    parser.add_argument("--json", help="write the figures here")
    parser.add_argument("--markdown", help="write the tables here")
    parser.add_argument("--plot", help="write the frontier plot here (PNG)")
    args = parser.parse_args(argv)
    if not args.run and not args.dev_run:
        parser.error("give at least one --run or --dev-run")
    runs = {label: row_stats(load(path)) for label, path in labelled(args.run, "--run")}
    dev = {label: row_stats(load(path)) for label, path in labelled(args.dev_run, "--dev-run")}
    report = {"tool": "seam_variants_report", "goal": GOAL, "runs": runs, "dev_runs": dev, "selection": select(dev)}
    chosen = (report["selection"] or {}).get("key")
    if chosen:
        report["recommended"] = {label: run["rows"].get(chosen) for label, run in runs.items()}
    text = markdown(report)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text + "\n")
    if args.plot:
        plot(report, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
