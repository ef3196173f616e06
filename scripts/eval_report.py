#!/usr/bin/python3
"""Turns seam-eval JSON into the seed paper's tables (Markdown) and plots (PNG).

    scripts/eval_report.py RESULT.json[.gz] [--markdown OUT.md] [--plots DIR] [--prefix eval]
                           [--pair T3:5] [--compare-methods baseline,seam]

Tables, shaped like seam-paper.tex's:
  1 (tab:main)             the "main" rows: success, BJ, IJ, CD, AV_b and the denoising-loop
                           cost (Extra, Step, Chunk, D-Cost), plus the measured guidance ms
                           per step and queries per control step (ACT-TE queries every step)
  2 (tab:per_task_success) success per task for every main row, best in bold
  3 (tab:ablation)         the lambda-dims grid, when the run has it
  4 (tab:window_sweep)     the window grid, when the run has it
  5 (paired)               every method's success against the baseline's on the same
                           episodes: the difference in points, its 95 % interval (paired,
                           task-stratified bootstrap) and the exact McNemar p (paired_stats.py)
  6 (frontier)             every SEAM setting's success difference and BJ change against the
                           baseline on the same episodes; which keep success within 3 points
                           while cutting BJ by at least 20 %
  7 (collisions)           where each main method's collisions happen: the route's first
                           obstacle or a later one, and while carrying (failure_sites.py)
  C (ceiling)              with --ceiling FILE: seam_export.mlp_ceiling's in-process rows
Plots:
  <prefix>_tradeoff.png     D-Cost against BJ, each point labelled with its success %
  <prefix>_frontier.png     Table 6 as a plot: BJ change against success difference
  <prefix>_joins_xy.png     the x-y path of one paired episode under two methods, chunk
                            boundaries marked
  <prefix>_joins_actions.png  that episode's actions per dim around its roughest joins
The paired episode is --pair TASK:EPISODE, or else the one where the first compared method
(the baseline) has the largest boundary jerk: the clearest view of a bifurcating join, and
named as such in the plot title. The Markdown is printed and, with --markdown, written.
Runs with Debian's python3 (numpy, matplotlib); nothing else.
"""
import argparse
import gzip
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import failure_sites  # noqa: E402
import paired_stats  # noqa: E402
import seam_variants_report  # noqa: E402


def load(path):
    opener = gzip.open if path.endswith(".gz") else open
    with opener(path, "rt") as f:
        return json.load(f)


def methods_in(run, group):
    return [(key, m) for key, m in run["methods"].items() if group in m.get("groups", [])]


def scale_exponent(values):
    """The power p with max(values)·10^p in [1, 10), 0 for values of 1 and up."""
    top = max((abs(v) for v in values if v is not None), default=0.0)
    if top <= 0.0 or top >= 1.0:
        return 0
    return -int(math.floor(math.log10(top)))


def scaled_header(name, p):
    return name if p == 0 else f"{name} (×10⁻{superscript(p)})"


def superscript(n):
    return str(n).translate(str.maketrans("0123456789", "⁰¹²³⁴⁵⁶⁷⁸⁹"))


def fmt(value, digits, p=0, bold=False):
    if value is None:
        return "–"
    text = f"{value * 10 ** p:.{digits}f}"
    return f"**{text}**" if bold else text


def best_flags(values, lower_is_better):
    """Marks every value equal to the best one (ties all bold), as the paper does."""
    present = [v for v in values if v is not None]
    if not present:
        return [False] * len(values)
    best = min(present) if lower_is_better else max(present)
    return [v is not None and math.isclose(v, best, rel_tol=1e-9, abs_tol=1e-12) for v in values]


def run_header(run):
    m, s = run["model"], run["settings"]
    machine = run.get("machine", {})
    return (
        f"{m['name']} ({m.get('config', '')}, version {m.get('version', '')}), K = {s['execute_steps']}, "
        f"N = {s['num_steps']}, d = {s.get('delay_steps', 0)}, seed {s['seed']}; "
        f"{run.get('episodes_total', 0)} episodes in {run.get('wall_s', 0.0):.0f} s "
        f"({run.get('episodes_per_s', 0.0):.2f} episodes/s, {s.get('parallel', 1)} in flight) on "
        f"{machine.get('cpu', '?')} ({machine.get('hardware_threads', '?')} threads), {run.get('date', '')}"
    )


def display_name(key, m):
    names = {"baseline": "π0.5-bifurcation (Baseline)", "act-te": "+ ACT-TE", "rtc": "+ RTC",
             "rtc-nojac": "+ RTC (no Jacobian)", "bid": "+ BID", "seam": "+ SEAM (server default)",
             "seam-paper": "+ SEAM (paper's setting)"}
    if key in names:
        return names[key]
    return f"+ {key}" if m.get("kind") != "baseline" else key


def short_name(key):
    return {"baseline": "Base.", "seam": "SEAM", "seam-paper": "SEAM (paper)", "rtc": "RTC",
            "rtc-nojac": "RTC (no Jac.)", "bid": "BID", "act-te": "ACT-TE"}.get(key, key)


def main_table(run):
    rows = methods_in(run, "main")
    if not rows:
        return ""
    q = [m for _, m in rows]
    p_jerk = scale_exponent([m["BJ"] for m in q] + [m["IJ"] for m in q] + [m["CD"] for m in q])
    p_av = scale_exponent([m["AV_b"] for m in q])
    flags = {
        "success_pct": best_flags([m["success_pct"] for m in q], False),
        "BJ": best_flags([m["BJ"] for m in q], True),
        "IJ": best_flags([m["IJ"] for m in q], True),
        "CD": best_flags([m["CD"] for m in q], True),
        "AV_b": best_flags([m["AV_b"] for m in q], True),
    }
    episodes = sorted({m["episodes_per_task"] for m in q})
    lines = [
        f"**Table 1.** Closed-loop results on the bifurcation suite ({len(run['tasks'])} tasks, "
        f"{'/'.join(map(str, episodes))} episodes per task). Smoothness on executed actions, "
        "accumulated per task then averaged over tasks; lower is smoother. Extra and Step: "
        "denoising-loop ms per Euler step; Chunk: ms per chunk query (server-side, medians over "
        "the method's guided queries); D-Cost: Chunk relative to the baseline. q/step: queries "
        "per control step (ACT-TE queries at every step, so its real cost per step is "
        "q/step × Chunk).",
        "",
        f"| Method | Succ.% ↑ | {scaled_header('BJ', p_jerk)} ↓ | {scaled_header('IJ', p_jerk)} ↓ | "
        f"{scaled_header('CD', p_jerk)} ↓ | {scaled_header('AV_b', p_av)} ↓ | Extra ↓ | Step ↓ | "
        "Chunk ↓ | D-Cost ↓ | guidance ms/step | q/step |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for i, (key, m) in enumerate(rows):
        t = m["timing"]
        d_cost = t.get("d_cost")
        lines.append(
            f"| {display_name(key, m)} | {fmt(m['success_pct'], 1, bold=flags['success_pct'][i])} | "
            f"{fmt(m['BJ'], 3, p_jerk, flags['BJ'][i])} | {fmt(m['IJ'], 3, p_jerk, flags['IJ'][i])} | "
            f"{fmt(m['CD'], 3, p_jerk, flags['CD'][i])} | {fmt(m['AV_b'], 3, p_av, flags['AV_b'][i])} | "
            f"{fmt(t.get('extra_ms_per_step'), 3)} | {fmt(t['step_ms'], 3)} | {fmt(t['chunk_ms'], 2)} | "
            f"{'–' if d_cost is None else f'{d_cost:.2f}×'} | {fmt(t['guidance_ms_per_step'], 4)} | "
            f"{fmt(t['queries_per_step'], 3)} |"
        )
    return "\n".join(lines)


def per_task_table(run):
    rows = methods_in(run, "main")
    if not rows:
        return ""
    header = "| Task | " + " | ".join(f"{short_name(k)}%" for k, _ in rows) + " |"
    lines = [
        "**Table 2.** Success rate per task (%). Best values in each row in bold; ties all bold.",
        "",
        header,
        "| --- |" + " ---: |" * len(rows),
    ]
    for i, task in enumerate(run["tasks"]):
        values = [m["per_task"][i]["success_pct"] if i < len(m["per_task"]) else None for _, m in rows]
        bold = best_flags(values, False)
        lines.append(f"| {task['label']} {task['name']} | " +
                     " | ".join(fmt(v, 1, bold=b) for v, b in zip(values, bold)) + " |")
    overall = [m["success_pct"] for _, m in rows]
    bold = best_flags(overall, False)
    lines.append("| **Overall** | " + " | ".join(fmt(v, 1, bold=b) for v, b in zip(overall, bold)) + " |")
    failure_lines = []
    for key, m in rows:
        failures = m.get("failures", {})
        if failures:
            failure_lines.append(f"{key}: " + ", ".join(f"{n} {c}" for n, c in sorted(failures.items())))
    if failure_lines:
        lines += ["", "Failures by outcome — " + "; ".join(failure_lines) + "."]
    return "\n".join(lines)


def seam_rows(run, group):
    rows = []
    for key, m in methods_in(run, group):
        if m["kind"] == "seam":
            rows.append((key, m))
    return rows


def baseline_row(run, group):
    for key, m in methods_in(run, group):
        if m["kind"] == "baseline":
            return key, m
    for key, m in run["methods"].items():
        if m["kind"] == "baseline":
            return key, m
    return None


def ablation_table(run):
    rows = seam_rows(run, "lambda-dims")
    if not rows:
        return ""
    order = {"all": 0, "position": 1}
    rows.sort(key=lambda r: (order.get(r[1]["effective"]["dims"], 2), r[1]["effective"]["lambda"]))
    base = baseline_row(run, "lambda-dims")
    ms = [m for _, m in rows]
    p = scale_exponent([m["BJ"] for m in ms] + [m["IJ"] for m in ms] + [m["CD"] for m in ms] +
                       ([base[1]["BJ"]] if base else []))
    flags = {
        "success_pct": best_flags([m["success_pct"] for m in ms], False),
        "BJ": best_flags([m["BJ"] for m in ms], True),
        "IJ": best_flags([m["IJ"] for m in ms], True),
        "CD": best_flags([m["CD"] for m in ms], True),
    }
    episodes = sorted({m["episodes_per_task"] for m in ms})
    lines = [
        "**Table 3.** Ablation of SEAM guidance strength λ and dimension selection "
        f"({'/'.join(map(str, episodes))} episodes per task). \"position\": guidance on the position "
        "dims only; \"all\": every action dim. Best guided values in bold.",
        "",
        f"| Dims | λ | M | Succ.% ↑ | {scaled_header('BJ', p)} ↓ | {scaled_header('IJ', p)} ↓ | "
        f"{scaled_header('CD', p)} ↓ | Ep./task |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    if base:
        b = base[1]
        lines.append(f"| none | – | – | {fmt(b['success_pct'], 1)} | {fmt(b['BJ'], 3, p)} | "
                     f"{fmt(b['IJ'], 3, p)} | {fmt(b['CD'], 3, p)} | {b['episodes_per_task']} |")
    for i, (_, m) in enumerate(rows):
        e = m["effective"]
        dims = {"position": "pos"}.get(e["dims"], e["dims"])
        lines.append(
            f"| {dims} | {e['lambda']:.2f} | {e['window']} | {fmt(m['success_pct'], 1, bold=flags['success_pct'][i])} | "
            f"{fmt(m['BJ'], 3, p, flags['BJ'][i])} | {fmt(m['IJ'], 3, p, flags['IJ'][i])} | "
            f"{fmt(m['CD'], 3, p, flags['CD'][i])} | {m['episodes_per_task']} |"
        )
    return "\n".join(lines)


def window_table(run):
    rows = seam_rows(run, "window")
    if not rows:
        return ""
    rows.sort(key=lambda r: r[1]["effective"]["window"])
    base = baseline_row(run, "window")
    ms = [m for _, m in rows]
    p = scale_exponent([m["BJ"] for m in ms] + [m["CD"] for m in ms] + ([base[1]["BJ"]] if base else []))
    flags = {"BJ": best_flags([m["BJ"] for m in ms], True), "CD": best_flags([m["CD"] for m in ms], True)}
    lam = ms[0]["effective"]["lambda"]
    episodes = sorted({m["episodes_per_task"] for m in ms})
    lines = [
        f"**Table 4.** Sweep of the SEAM guided-window length M (λ = {lam:g}, all dims; "
        f"{'/'.join(map(str, episodes))} episodes per task). Best values in bold.",
        "",
        f"| Setting | M | Succ.% ↑ | {scaled_header('BJ', p)} ↓ | {scaled_header('CD', p)} ↓ | Ep./task |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    if base:
        b = base[1]
        lines.append(f"| Baseline | – | {fmt(b['success_pct'], 1)} | {fmt(b['BJ'], 3, p)} | "
                     f"{fmt(b['CD'], 3, p)} | {b['episodes_per_task']} |")
    for i, (_, m) in enumerate(rows):
        lines.append(f"| SEAM | {m['effective']['window']} | {fmt(m['success_pct'], 1)} | "
                     f"{fmt(m['BJ'], 3, p, flags['BJ'][i])} | {fmt(m['CD'], 3, p, flags['CD'][i])} | "
                     f"{m['episodes_per_task']} |")
    return "\n".join(lines)


def _p_value(p):
    if p is None:
        return "–"
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def _interval(ci):
    return "–" if ci[0] is None else f"[{ci[0]:+.1f}, {ci[1]:+.1f}]"


def paired_table(run):
    base = baseline_row(run, "main")
    if base is None:
        return ""
    lines = [
        "**Table 5.** Success against the baseline on the same episodes (paired seeds): the "
        "difference in points, its 95 % interval (bootstrap over episodes, stratified by task), "
        "the discordant pairs (b: only the method succeeds, c: only the baseline) and the exact "
        "McNemar p.",
        "",
        "| Method | Pairs | Δ success (pts) | 95 % CI | b / c | McNemar p |",
        "| --- | ---: | ---: | --- | ---: | ---: |",
    ]
    for key, m in run["methods"].items():
        if key == base[0]:
            continue
        st = paired_stats.paired_success(run, key, base[0])
        if not st["pairs"]:
            continue
        lines.append(f"| {display_name(key, m) if 'main' in m.get('groups', []) else key} | {st['pairs']} | "
                     f"{st['diff_pts']:+.1f} | {_interval(st['ci95'])} | {st['b']} / {st['c']} | "
                     f"{_p_value(st['mcnemar_p'])} |")
    return "\n".join(lines)


def frontier_table(run):
    base = baseline_row(run, "main")
    if base is None:
        return ""
    points = paired_stats.frontier(run, base[0])
    if not points:
        return ""
    points.sort(key=lambda p: (p["dims"] or "", p["lambda"] or 0.0, p["window"] or 0, p["key"]))
    tol, cut = paired_stats.SUCCESS_TOLERANCE_PTS, paired_stats.BJ_CUT_PCT
    lines = [
        f"**Table 6.** SEAM's settings against the baseline on the same episodes: success "
        f"difference (points, 95 % CI) and BJ change (%). ✓: keeps success within {tol:g} points "
        f"and cuts BJ by at least {cut:g} %. BJ reference: the baseline's BJ on the same episodes.",
        "",
        "| Row | Setting | Ep./task | Δ success (pts) | 95 % CI | BJ change | ✓ |",
        "| --- | --- | ---: | ---: | --- | ---: | :---: |",
    ]
    for p in points:
        if p["diff_pts"] is None or p["bj_change_pct"] is None:
            continue  # no episode pairs with the baseline (its rows were not recorded)
        ok = "✓" if p["keeps_success"] and p["cuts_bj"] else ""
        ref = "" if p["bj_reference"] == "paired" else " (vs overall)"
        setting = seam_variants_report.describe(run["methods"][p["key"]].get("effective", {}))
        lines.append(f"| {p['key']} | {setting} | {p['episodes_per_task']} | "
                     f"{p['diff_pts']:+.1f} | {_interval(p['ci95'])} | {p['bj_change_pct']:+.0f} %{ref} | {ok} |")
    return "\n".join(lines)


def collision_table(run):
    rows = [(k, m, failure_sites.collision_sites(run, k)) for k, m in methods_in(run, "main")]
    rows = [r for r in rows if r[2]["collisions"] and r[2]["unlocated"] < r[2]["collisions"]]
    if not rows:
        return ""
    lines = [
        "**Table 7.** Where the collisions happen: at the route's first obstacle (ranked by distance "
        "from the start; a gapped wall is one obstacle) or a later one, and how many while carrying "
        "the object. Per task: first/later.",
        "",
        "| Method | Collisions | First obstacle | Later | Carrying | " +
        " | ".join(t["label"] for t in run["tasks"]) + " |",
        "| --- | ---: | ---: | ---: | ---: |" + " ---: |" * len(run["tasks"]),
    ]
    for key, m, c in rows:
        per = [c["per_task"].get(t["label"], {"first": 0, "later": 0}) for t in run["tasks"]]
        lines.append(f"| {display_name(key, m)} | {c['collisions']} | {c['first']} | {c['later']} | {c['carrying']} | " +
                     " | ".join(f"{p['first']}/{p['later']}" for p in per) + " |")
    return "\n".join(lines)


def ceiling_table(ceiling):
    if not ceiling:
        return ""
    a = ceiling["args"]
    lines = [
        f"**Table C.** Reference ceiling (not served): a plain flow-matching MLP "
        f"({a['depth']} × {a['width']}, {ceiling['param_count']:,} parameters) that sees the continuous "
        f"state and a task one-hot, trained on the same demos with the same objective "
        f"({ceiling['train']['samples']:,} samples, {ceiling['train']['seconds'] / 60:.1f} min), run in process "
        f"with the same Euler sampler, K and VLS, {a['episodes_per_task']} episodes per task "
        "(seam_export.mlp_ceiling).",
        "",
        "| Method | Succ.% | BJ | IJ | BJ/IJ | CD |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for key, m in ceiling["methods"].items():
        lines.append(f"| {short_name(key)} | {m['success_pct']:.1f} | {m['BJ']:.5f} | {m['IJ']:.5f} | "
                     f"{m['BJ_over_IJ']:.2f} | {m['CD']:.5f} |")
    lines += ["", "Per task (%): " + "; ".join(
        f"{short_name(key)} " + " ".join(f"{t['success_pct']:.0f}" for t in m["per_task"])
        for key, m in ceiling["methods"].items())]
    return "\n".join(lines)


def markdown(run, ceiling=None):
    parts = [run_header(run), main_table(run), per_task_table(run), ablation_table(run), window_table(run),
             paired_table(run), frontier_table(run), collision_table(run), ceiling_table(ceiling)]
    return "\n\n".join(p for p in parts if p) + "\n"


# ---------------------------------------------------------------------------------- plots


def episode_jerks(actions, k):
    """Per-step jerk j_t at centres 1..T-2 and whether each centre is a boundary (t mod K = 0)."""
    a = np.asarray(actions, dtype=float)
    if len(a) < 3:
        return np.zeros(0), np.zeros(0, dtype=bool)
    j = np.linalg.norm(a[2:] - 2 * a[1:-1] + a[:-2], axis=1)
    centres = np.arange(1, len(a) - 1)
    return j, centres % k == 0


def episode_boundary_jerk(actions, k):
    j, boundary = episode_jerks(actions, k)
    return float(j[boundary].mean()) if boundary.any() else 0.0


def pick_pair(run, first, second, pair=None):
    """(task, episode) of the paired episode to draw, and why it was chosen."""
    k = run["settings"]["execute_steps"]
    eps = {}
    for e in run["episodes"]:
        if e["method"] in (first, second) and "actions" in e:
            eps[(e["method"], e["task"], e["episode"])] = e
    if pair is not None:
        label, episode = pair.split(":")
        task = next((t["index"] for t in run["tasks"] if t["label"] == label or t["name"] == label), None)
        if task is None:
            raise SystemExit(f"eval_report: --pair {pair}: no task '{label}' in this run")
        key = (task, int(episode))
        if (first, *key) not in eps or (second, *key) not in eps:
            raise SystemExit(f"eval_report: --pair {pair}: no trajectories of {first} and {second} there")
        return key, "chosen with --pair"
    candidates = [(episode_boundary_jerk(e["actions"], k), t, ep)
                  for (m, t, ep), e in eps.items() if m == first and (second, t, ep) in eps]
    if not candidates:
        return None, ""
    _, task, episode = max(candidates)
    return (task, episode), f"the episode with {first}'s largest boundary jerk"


def plot_tradeoff(run, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [(k, m) for k, m in methods_in(run, "main") if m["timing"].get("d_cost") is not None]
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    if not rows:
        ax.text(0.5, 0.5, "no baseline row: D-Cost undefined", ha="center", va="center", transform=ax.transAxes)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    base_q = next((m["timing"]["queries_per_step"] for k, m in rows if m["kind"] == "baseline"), None)
    for i, (key, m) in enumerate(rows):
        c = colors[i % len(colors)]
        x, y = m["timing"]["d_cost"], m["BJ"]
        ax.scatter([x], [y], s=70, color=c, zorder=3, label=f"{key} ({m['success_pct']:.1f} % success)")
        ax.annotate(f"{key}\n{m['success_pct']:.1f} %", (x, y), xytext=(7, 5), textcoords="offset points",
                    fontsize=8, color=c)
        q = m["timing"]["queries_per_step"]
        if base_q and q > 1.5 * base_q:
            # ACT-TE: each query costs a baseline query, but it queries every control step.
            xs = x * q / base_q
            ax.scatter([xs], [y], s=70, facecolors="none", edgecolors=c, zorder=3)
            ax.annotate("", xy=(xs, y), xytext=(x, y), arrowprops=dict(arrowstyle="->", color=c, lw=0.8))
            ax.annotate(f"{key} per control step\n({q / base_q:.0f}× the queries)", (xs, y), xytext=(-10, 8),
                        textcoords="offset points", fontsize=8, color=c, ha="right")
    if rows and any(m["timing"]["queries_per_step"] > 1.5 * (base_q or 1e9) for _, m in rows):
        from matplotlib.ticker import FixedLocator, NullLocator

        ax.set_xscale("log")
        ax.xaxis.set_major_locator(FixedLocator([0.5, 1, 2, 5, 10, 20, 50, 100, 200]))
        ax.xaxis.set_minor_locator(NullLocator())
    from matplotlib.ticker import FuncFormatter

    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}×"))
    ax.margins(x=0.12, y=0.15)  # room for the point labels inside the axes
    ax.set_xlabel("D-Cost (denoising time per query ÷ baseline's; hollow: per control step)")
    ax.set_ylabel("BJ: boundary jerk (lower is smoother)")
    ax.set_title("Cost–smoothness trade-off, closed loop on the bifurcation suite")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def draw_task(ax, task):
    """Obstacles (grey), the goal region and, for pick-place, the object, when the JSON has them."""
    from matplotlib.patches import Circle, Rectangle

    ax.add_patch(Rectangle((-1, -1), 2, 2, fill=False, color="black", lw=0.8))  # the world's bounds
    for cx, cy, r in task.get("pillars", []):
        ax.add_patch(Circle((cx, cy), r, color="#999999", alpha=0.6, lw=0))
    for x0, y0, x1, y1 in task.get("walls", []):
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color="#999999", alpha=0.6, lw=0))
    if "goal" in task:
        gx, gy = task["goal"]
        ax.add_patch(Circle((gx, gy), task.get("goal_radius", 0.05), fill=False, ls="--", color="#2ca02c", lw=1.2))
        ax.annotate("goal", (gx, gy), ha="center", va="center", fontsize=8, color="#2ca02c")
    if "object" in task:
        ox, oy = task["object"]
        ax.scatter([ox], [oy], marker="s", s=50, color="#8c564b", zorder=3, label="object")


def plot_joins(run, xy_path, actions_path, methods=("baseline", "seam"), pair=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first, second = methods
    chosen, why = pick_pair(run, first, second, pair)
    k = run["settings"]["execute_steps"]
    if chosen is None:
        for path in (xy_path, actions_path):
            fig, ax = plt.subplots(figsize=(6, 3))
            ax.text(0.5, 0.5, f"no paired trajectories of {first} and {second} in this run",
                    ha="center", va="center", transform=ax.transAxes)
            ax.set_axis_off()
            fig.savefig(path, dpi=100)
            plt.close(fig)
        return None
    task, episode = chosen
    task_info = next(t for t in run["tasks"] if t["index"] == task)
    eps = {e["method"]: e for e in run["episodes"]
           if e["task"] == task and e["episode"] == episode and e["method"] in methods and "actions" in e}
    colors = {first: "#d62728", second: "#1f77b4"}
    title = (f"{task_info['label']} {task_info['name']}, episode {episode}: {first} vs {second}, "
             f"same start and noise\n({why})")

    fig, ax = plt.subplots(figsize=(7.0, 6.2))
    draw_task(ax, task_info)
    for m in methods:
        e = eps[m]
        p = np.asarray(e["positions"], dtype=float)
        ax.plot(p[:, 0], p[:, 1], color=colors[m], lw=1.4,
                label=f"{m}: {e['outcome']} after {e['steps']} steps")
        joins = p[k::k][: max(0, (len(p) - 1) // k)]
        ax.scatter(joins[:, 0], joins[:, 1], s=18, color=colors[m], marker="o", zorder=3,
                   edgecolors="white", linewidths=0.5)
    start = np.asarray(eps[first]["positions"][0])
    ax.scatter([start[0]], [start[1]], marker="*", s=160, color="black", zorder=4, label="start")
    ax.scatter([], [], s=18, color="gray", label=f"chunk joins (every K = {k} steps)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8, framealpha=0.9)
    fig.tight_layout()
    fig.savefig(xy_path, dpi=130)
    plt.close(fig)

    # Actions per dim around the first method's roughest join: two chunks either side.
    a_first = np.asarray(eps[first]["actions"], dtype=float)
    j, boundary = episode_jerks(a_first, k)
    centres = np.arange(1, len(a_first) - 1)
    focus = int(centres[boundary][np.argmax(j[boundary])]) if boundary.any() else k
    lo = max(0, focus - 2 * k)
    hi = min(max(len(eps[m]["actions"]) for m in methods), focus + 2 * k + 1)
    dims = ["dx", "dy", "dg"]
    fig, axes = plt.subplots(len(dims), 1, figsize=(7.5, 6.4), sharex=True)
    for d, ax in enumerate(axes):
        for m in methods:
            a = np.asarray(eps[m]["actions"], dtype=float)
            steps = np.arange(len(a))
            sel = (steps >= lo) & (steps < hi)
            ax.plot(steps[sel], a[sel, d], color=colors[m], lw=1.3, marker=".", ms=3, label=m)
        for t in range(((lo + k - 1) // k) * k, hi, k):
            if t > 0:
                ax.axvline(t - 0.5, color="gray", lw=0.8, ls="--", alpha=0.7)
        ax.set_ylabel(dims[d])
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, framealpha=0.9)
    axes[0].set_title(f"{task_info['label']} {task_info['name']}, episode {episode}: executed actions around "
                      f"joins\n(dashed: chunk switches every K = {k}; {first}'s roughest join is at step {focus})",
                      fontsize=9)
    axes[-1].set_xlabel("control step")
    fig.tight_layout()
    fig.savefig(actions_path, dpi=130)
    plt.close(fig)
    return chosen


def plot_frontier(run, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    base = baseline_row(run, "main")
    points = paired_stats.frontier(run, base[0]) if base else []
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    tol, cut = paired_stats.SUCCESS_TOLERANCE_PTS, paired_stats.BJ_CUT_PCT
    ax.axhspan(-tol, 100, xmin=0, xmax=1, color="tab:green", alpha=0.06)
    ax.axhline(-tol, color="tab:green", lw=0.8, ls="--")
    ax.axvline(-cut, color="tab:green", lw=0.8, ls="--")
    markers = {"all": "o", "position": "s"}
    for p in points:
        if p["diff_pts"] is None or p["bj_change_pct"] is None:
            continue
        good = p["keeps_success"] and p["cuts_bj"]
        ax.errorbar([p["bj_change_pct"]], [p["diff_pts"]],
                    yerr=[[p["diff_pts"] - p["ci95"][0]], [p["ci95"][1] - p["diff_pts"]]],
                    fmt=markers.get(p["dims"], "^"), color="tab:green" if good else "tab:gray",
                    ms=6, capsize=2, lw=0.8)
        ax.annotate(f"λ{p['lambda']:g} M{p['window']}{'' if p['dims'] == 'all' else ' pos'}",
                    (p["bj_change_pct"], p["diff_pts"]), xytext=(4, 3), textcoords="offset points", fontsize=7)
    if not points:
        ax.text(0.5, 0.5, "no SEAM rows", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("BJ change against the baseline on the same episodes (%)")
    ax.set_ylabel("success difference (points, 95 % CI)")
    ax.set_title(f"SEAM settings: keep success within {tol:g} pts (above the line), cut BJ ≥ {cut:g} % (left)")
    ax.set_ylim(top=max([p["ci95"][1] for p in points if p["ci95"][1] is not None] + [tol]) + 2)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", help="seam-eval --json output (.json or .json.gz)")
    parser.add_argument("--markdown", help="write the tables here")
    parser.add_argument("--plots", help="directory for the PNGs (none written without it)")
    parser.add_argument("--prefix", default="eval", help="PNG file name prefix")
    parser.add_argument("--pair", help="paired episode to draw, TASK:EPISODE (e.g. T3:5)")
    parser.add_argument("--compare-methods", default="baseline,seam",
                        help="the two methods drawn in the join plots")
    parser.add_argument("--ceiling", help="seam_export.mlp_ceiling JSON: adds its rows as Table C")
    args = parser.parse_args(argv)

    run = load(args.json)
    text = markdown(run, load(args.ceiling) if args.ceiling else None)
    if args.plots:
        os.makedirs(args.plots, exist_ok=True)
        first, second = args.compare_methods.split(",")
        plot_tradeoff(run, os.path.join(args.plots, f"{args.prefix}_tradeoff.png"))
        plot_frontier(run, os.path.join(args.plots, f"{args.prefix}_frontier.png"))
        chosen = plot_joins(run, os.path.join(args.plots, f"{args.prefix}_joins_xy.png"),
                            os.path.join(args.plots, f"{args.prefix}_joins_actions.png"),
                            (first, second), args.pair)
        base = os.path.dirname(os.path.abspath(args.markdown)) if args.markdown else os.getcwd()
        captions = [("tradeoff", "cost–smoothness trade-off"), ("frontier", "SEAM settings frontier"),
                    ("joins_xy", "paired episode, x-y path"),
                    ("joins_actions", "paired episode, actions around joins")]
        text += "\n"
        for name, caption in captions:
            rel = os.path.relpath(os.path.join(args.plots, f"{args.prefix}_{name}.png"), base)
            text += f"![{caption}]({rel})\n"
        if chosen:
            task = next(t for t in run["tasks"] if t["index"] == chosen[0])
            text += f"\nJoin plots: {task['label']} {task['name']}, episode {chosen[1]}.\n"
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
