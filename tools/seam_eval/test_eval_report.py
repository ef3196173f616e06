"""scripts/eval_report.py on a small constructed seam-eval JSON: table rows, bold best values,
the ablation tables, that the PNGs are written, and a --model-versions run's "@v" keys."""
import importlib.util
import json
import os
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "..", "..", "scripts", "eval_report.py")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def load_report_module():
    spec = importlib.util.spec_from_file_location("eval_report", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def method(kind, groups, success, bj, ij, cd, av, chunk, per_task, effective=None, q_per_step=0.1,
           d_cost=None, extra=None, episodes=2):
    return {
        "kind": kind, "server_method": "baseline" if kind == "act-te" else kind, "groups": groups,
        "params": {}, "effective": effective or {}, "episodes_per_task": episodes,
        "episodes": episodes * len(per_task), "success_pct": success,
        "BJ": bj, "IJ": ij, "CD": cd, "AV_b": av, "boundary_count": 10, "interior_count": 90,
        "failures": {"collision": 1} if success < 100 else {},
        "per_task": [{"task": i, "label": f"T{i + 1}", "name": f"task_{i}", "episodes": episodes,
                      "successes": 0, "success_pct": s, "failures": {}, "mean_steps": 30.0,
                      "BJ": bj, "IJ": ij, "CD": cd, "AV_b": av} for i, s in enumerate(per_task)],
        "timing": {"chunk_ms": chunk, "step_ms": chunk / 10, "extra_ms_per_step": extra, "d_cost": d_cost,
                   "guidance_ms_per_step": 0.001, "total_ms": chunk + 1, "queue_ms": 0.1, "prefix_ms": 1.0,
                   "latency_ms": chunk + 2, "blocked_ms": chunk + 2, "num_steps": 10, "queries": 20,
                   "guided_queries": 18, "skipped": {}, "queries_per_step": q_per_step,
                   "denoise_ms_per_control_step": chunk * q_per_step},
    }


def episode(method_key, task, ep, steps, wobble):
    # A path along x whose dy flips sign at every chunk join (K = 5) by `wobble`.
    actions = [[0.01, wobble * (1 if (t // 5) % 2 else -1), 0.0] for t in range(steps)]
    positions = [[0.0, 0.0]]
    for a in actions:
        positions.append([positions[-1][0] + a[0], positions[-1][1] + a[1]])
    return {"method": method_key, "task": task, "label": f"T{task + 1}", "episode": ep,
            "sim_seed": 1, "chunk_seed": 2, "outcome": "success", "steps": steps, "wall_ms": 1.0,
            "actions": actions, "positions": positions,
            "queries": [{"step": t, "denoise_us": 1000, "guidance_us": 1, "queue_us": 0, "prefix_us": 10,
                         "total_us": 1100, "num_steps": 10, "requested": "seam", "applied": "seam",
                         "skipped_reason": "", "inference_delay": 0, "latency_ms": 1.2}
                        for t in range(0, steps, 5)]}


@pytest.fixture
def run():
    seam_eff = {"lambda": 0.1, "window": 20, "dims": "all"}
    methods = {
        "baseline": method("baseline", ["main", "lambda-dims", "window"], 90.0, 0.0200, 0.0100, 0.0150,
                           0.00004, 10.0, [80.0, 100.0], d_cost=1.0, extra=0.0),
        "act-te": method("act-te", ["main"], 70.0, 0.0050, 0.0050, 0.0060, 0.000001, 10.2, [60.0, 80.0],
                         effective={"k": 0.01}, q_per_step=1.0, d_cost=1.02, extra=0.002),
        "seam": method("seam", ["main", "lambda-dims", "window"], 95.0, 0.0120, 0.0090, 0.0100, 0.00002,
                       10.1, [90.0, 100.0], effective=seam_eff, d_cost=1.01, extra=0.001),
    }
    for lam in (0.05, 0.15, 0.2):
        for dims in ("all", "position"):
            methods[f"seam:lambda={lam},dims={dims},window=20"] = method(
                "seam", ["lambda-dims"], 93.0, 0.0130 + lam / 100, 0.009, 0.011, 0.00002, 10.1,
                [90.0, 96.0], effective={"lambda": lam, "window": 20, "dims": dims})
    methods["seam:lambda=0.1,dims=position,window=20"] = method(
        "seam", ["lambda-dims"], 92.0, 0.0110, 0.009, 0.0105, 0.00002, 10.1, [88.0, 96.0],
        effective={"lambda": 0.1, "window": 20, "dims": "position"})
    for window in (2, 10):
        methods[f"seam:lambda=0.1,dims=all,window={window}"] = method(
            "seam", ["window"], 94.0, 0.0150 - window / 2000, 0.009, 0.012, 0.00002, 10.1, [90.0, 98.0],
            effective={"lambda": 0.1, "window": window, "dims": "all"})
    return {
        "tool": "seam-eval", "schema_version": 1, "date": "2025-01-01T00:00:00Z", "target": "x:1",
        "wall_s": 10.0, "episodes_total": 8, "episodes_per_s": 0.8,
        "model": {"name": "bifurcation", "config": "bifurcation", "version": "abc"},
        "machine": {"cpu": "test CPU", "hardware_threads": 2},
        "settings": {"seed": 0, "execute_steps": 5, "num_steps": 10, "delay_steps": 0, "parallel": 2,
                     "episodes_per_task": 2, "ablation_episodes_per_task": 2,
                     "ablations": ["lambda-dims", "window"]},
        "tasks": [{"index": 0, "label": "T1", "name": "task_0", "prompt": "p", "kind": "reach", "max_steps": 50},
                  {"index": 1, "label": "T2", "name": "task_1", "prompt": "q", "kind": "reach", "max_steps": 50}],
        "methods": methods,
        "episodes": [episode("baseline", 0, 0, 30, 0.01), episode("seam", 0, 0, 30, 0.002),
                     episode("baseline", 1, 0, 30, 0.02), episode("seam", 1, 0, 30, 0.004)],
    }


def rows_of(text, first_cell):
    return [line for line in text.splitlines() if line.startswith(f"| {first_cell} ")]


def test_main_table_has_a_row_per_main_method_with_scaled_metrics(run):
    report = load_report_module()
    text = report.main_table(run)
    assert "BJ (×10⁻²)" in text  # 0.020 → 2.000
    baseline = rows_of(text, "π0.5-bifurcation (Baseline)")
    assert len(baseline) == 1
    cells = [c.strip() for c in baseline[0].strip("|").split("|")]
    assert cells[1] == "90.0" and cells[2] == "2.000" and cells[3] == "1.000"
    assert cells[9] == "1.00×"
    seam = rows_of(text, "+ SEAM")[0]
    assert "**95.0**" in seam  # best success
    act = [c.strip() for c in rows_of(text, "+ ACT-TE")[0].strip("|").split("|")]
    assert act[2] == "**0.500**"  # smoothest BJ
    assert act[-1] == "1.000"     # a query every control step
    assert not rows_of(text, "seam:lambda=0.05,dims=all,window=20")  # ablation rows stay out


def test_per_task_table_bolds_the_best_and_ties(run):
    text = load_report_module().per_task_table(run)
    t2 = rows_of(text, "T2 task_1")[0]
    assert t2.count("**100.0**") == 2  # baseline and SEAM tie
    overall = rows_of(text, "**Overall**")[0]
    assert "**95.0**" in overall and "90.0" in overall
    assert "collision 1" in text


def test_ablation_tables_are_ordered_like_the_papers(run):
    report = load_report_module()
    ablation = report.ablation_table(run)
    lines = [line for line in ablation.splitlines() if line.startswith("| ") and not line.startswith(("| Dims", "| ---"))]
    assert lines[0].startswith("| none |")
    dims_lambda = [tuple(c.strip() for c in line.strip("|").split("|")[:2]) for line in lines[1:]]
    assert dims_lambda == [("all", "0.05"), ("all", "0.10"), ("all", "0.15"), ("all", "0.20"),
                           ("pos", "0.05"), ("pos", "0.10"), ("pos", "0.15"), ("pos", "0.20")]
    window = report.window_table(run)
    ms = [line.strip("|").split("|")[1].strip() for line in window.splitlines() if line.startswith("| SEAM")]
    assert ms == ["2", "10", "20"]
    assert rows_of(window, "Baseline")


def test_pick_pair_takes_the_roughest_baseline_episode(run):
    chosen, why = load_report_module().pick_pair(run, "baseline", "seam")
    assert chosen == (1, 0)  # task 1's baseline wobbles twice as much
    assert "largest boundary jerk" in why


def test_command_line_writes_markdown_and_pngs(run, tmp_path):
    path = tmp_path / "run.json"
    path.write_text(json.dumps(run))
    out_md = tmp_path / "report.md"
    result = subprocess.run([sys.executable, SCRIPT, str(path), "--markdown", str(out_md),
                             "--plots", str(tmp_path / "plots"), "--prefix", "t"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert "**Table 1.**" in result.stdout and "**Table 4.**" in result.stdout
    assert "**Table 5.**" in result.stdout and "**Table 6.**" in result.stdout
    assert out_md.read_text() == result.stdout
    for name in ("t_tradeoff.png", "t_frontier.png", "t_joins_xy.png", "t_joins_actions.png"):
        png = tmp_path / "plots" / name
        assert png.exists(), name
        assert png.read_bytes()[:8] == PNG_MAGIC
        assert png.stat().st_size > 10_000  # a drawn figure, not an empty canvas


def test_bad_pair_is_a_clear_error(run, tmp_path):
    path = tmp_path / "run.json"
    path.write_text(json.dumps(run))
    result = subprocess.run([sys.executable, SCRIPT, str(path), "--plots", str(tmp_path), "--pair", "T9:0"],
                            capture_output=True, text=True, check=False)
    assert result.returncode != 0
    assert "no task 'T9'" in result.stderr


def versioned(run, versions=(12, 13)):
    """The run as `seam-eval --model-versions 12,13` writes it: every row once per version, keyed
    "<method>@v<N>", the episodes paired (same tasks and seeds) across versions."""
    out = dict(run)
    out["methods"] = {f"{key}@v{v}": dict(m, model_version=v) for v in versions for key, m in run["methods"].items()}
    out["episodes"] = [dict(e, method=f"{e['method']}@v{v}") for v in versions for e in run["episodes"]]
    out["settings"] = dict(run["settings"], model_versions=list(versions))
    return out


def test_versioned_keys_render_and_pair_across_versions(run, tmp_path):
    two = versioned(run)
    report = load_report_module()
    text = report.markdown(two)
    assert "+ seam@v13" in text and "baseline@v13" in text
    # The paired table compares against the first version's baseline, so the second
    # checkpoint's baseline gets a row of its own: the comparison of the two checkpoints.
    paired = report.paired_table(two)
    row = [line for line in paired.splitlines() if line.startswith("| baseline@v13 ")]
    assert row and "| 2 |" in row[0]  # both tasks' episode 0 pair up
    assert report.pick_pair(two, "baseline@v12", "baseline@v13")[0] == (1, 0)

    path = tmp_path / "run.json"
    path.write_text(json.dumps(two))
    result = subprocess.run([sys.executable, SCRIPT, str(path), "--plots", str(tmp_path / "plots"),
                             "--compare-methods", "baseline@v12,seam@v13"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "plots" / "eval_joins_xy.png").stat().st_size > 10_000
