"""scripts/paired_stats.py: paired success differences, McNemar's exact test, the SEAM frontier,
and eval_report.py's Tables 5, 6 and C on a constructed seam-eval JSON."""
import importlib.util
import math
import os
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPTS = os.path.join(HERE, "..", "..", "scripts")


def load(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(SCRIPTS, f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, SCRIPTS)
    spec.loader.exec_module(module)
    return module


def ep(method, task, e, outcome, wobble=None):
    out = {"method": method, "task": task, "episode": e, "outcome": outcome}
    if wobble is not None:  # dy flips at every join (K = 5): boundary jerk 2·wobble
        out["actions"] = [[0.01, wobble * (1 if (t // 5) % 2 else -1), 0.0] for t in range(30)]
    return out


def summary(kind, success, bj, episodes, effective=None, groups=("main",)):
    return {"kind": kind, "groups": list(groups), "effective": effective or {}, "episodes_per_task": episodes,
            "success_pct": success, "BJ": bj, "IJ": bj / 2, "CD": bj, "AV_b": 0.0}


@pytest.fixture
def run():
    # 2 tasks × 10 paired episodes. SEAM (λ 0.1, M 20) loses 3 baseline successes in task 0;
    # the λ 0.05 row (first 5 episodes per task) loses none. Smoothness: baseline wobble 0.01,
    # SEAM's half of it.
    episodes = []
    for task in (0, 1):
        for e in range(10):
            episodes.append(ep("baseline", task, e, "success", 0.01))
            lost = task == 0 and e < 3
            episodes.append(ep("seam", task, e, "collision" if lost else "success", 0.005))
            if e < 5:
                episodes.append(ep("seam:lambda=0.05", task, e, "success"))
    return {"settings": {"execute_steps": 5},
            "methods": {"baseline": summary("baseline", 100.0, 0.02, 10),
                        "seam": summary("seam", 85.0, 0.01, 10, {"lambda": 0.1, "window": 20, "dims": "all"}),
                        "seam:lambda=0.05": summary("seam", 100.0, 0.015, 5,
                                                    {"lambda": 0.05, "window": 20, "dims": "all"},
                                                    ("lambda-dims",))},
            "episodes": episodes}


def test_mcnemar_exact_is_the_binomial_tail():
    ps = load("paired_stats")
    assert ps.mcnemar_exact(0, 0) == 1.0
    assert ps.mcnemar_exact(0, 5) == pytest.approx(2 / 32)
    assert ps.mcnemar_exact(3, 3) == 1.0
    assert ps.mcnemar_exact(1, 9) == pytest.approx(2 * (1 + 10) / 1024)


def test_paired_success_counts_discordant_pairs_and_brackets_the_difference(run):
    st = load("paired_stats").paired_success(run, "seam", "baseline")
    assert st["pairs"] == 20 and (st["b"], st["c"]) == (0, 3)
    assert st["diff_pts"] == pytest.approx(-15.0)
    lo, hi = st["ci95"]
    assert lo < -15.0 < hi <= 0.0  # all losses are in one task: the interval never crosses 0
    assert st["mcnemar_p"] == pytest.approx(0.25)
    again = load("paired_stats").paired_success(run, "seam", "baseline")
    assert again == st  # a fixed bootstrap seed: the report is reproducible


def test_frontier_compares_bj_on_the_same_episodes(run):
    ps = load("paired_stats")
    points = {p["key"]: p for p in ps.frontier(run, "baseline")}
    seam = points["seam"]
    assert seam["bj_reference"] == "paired"
    # The baseline's boundary jerk recomputed from its actions: 0.01 flipping sign -> 0.02.
    assert seam["baseline_BJ"] == pytest.approx(0.02, rel=1e-6)
    assert seam["bj_change_pct"] == pytest.approx(-50.0)
    assert seam["cuts_bj"] and not seam["keeps_success"]  # -15 points
    low = points["seam:lambda=0.05"]
    assert low["pairs"] == 10 and low["diff_pts"] == 0.0 and low["keeps_success"]
    assert low["bj_change_pct"] == pytest.approx(-25.0) and low["cuts_bj"]


def test_report_tables_5_6_and_c(run):
    report = load("eval_report")
    run = dict(run, tasks=[{"index": 0, "label": "T1", "name": "a"}, {"index": 1, "label": "T2", "name": "b"}],
               model={"name": "pi05-bifurcation"})
    five = report.paired_table(run)
    assert "| 20 | -15.0 |" in five and "0 / 3" in five
    six = report.frontier_table(run)
    rows = [line for line in six.splitlines() if line.startswith("| seam")]
    assert len(rows) == 2 and rows[0].endswith("| ✓ |") and not rows[1].endswith("| ✓ |")
    assert rows[0].startswith("| seam:lambda=0.05 | λ 0.05, M 20 |")
    ceiling = {"args": {"depth": 4, "width": 512, "episodes_per_task": 50}, "param_count": 1000,
               "train": {"samples": 10, "seconds": 60.0},
               "methods": {"baseline": {"success_pct": 70.0, "BJ": 0.02, "IJ": 0.01, "BJ_over_IJ": 2.0, "CD": 0.01,
                                        "per_task": [{"success_pct": 60.0}, {"success_pct": 80.0}]}}}
    c = report.ceiling_table(ceiling)
    assert "| Base. | 70.0 |" in c and "Base. 60 80" in c
    assert math.isclose(report.paired_stats.BJ_CUT_PCT, 20.0)


def test_collision_sites_rank_obstacles_from_the_start_and_group_gapped_walls():
    fs = load("failure_sites")
    task = {"index": 0, "label": "T1", "kind": "pick_place", "start": [0.0, -0.9],
            "pillars": [[0.0, 0.5, 0.1]],
            "walls": [[-1.0, 0.0, -0.2, 0.1], [0.2, 0.0, 1.0, 0.1]]}  # one gapped wall at y 0..0.1
    groups = fs.obstacle_groups(task)
    assert [kind for kind, _ in groups] == ["wall", "pillar"] and len(groups[0][1]) == 2
    grasp = [[0.0, 0.01, 0.0]] * 3 + [[0.0, 0.0, 0.6]]  # the gripper closes: carrying
    run = {"tasks": [task], "episodes": [
        {"method": "b", "task": 0, "outcome": "collision", "positions": [[0.0, -0.9], [0.25, -0.01]],
         "actions": [[0.0, 0.01, 0.0]]},                                   # at the wall, open
        {"method": "b", "task": 0, "outcome": "collision", "positions": [[0.0, 0.39]], "actions": grasp},
        {"method": "b", "task": 0, "outcome": "collision"},                # no positions kept
        {"method": "b", "task": 0, "outcome": "success", "positions": [[0.0, 0.39]]},
        {"method": "other", "task": 0, "outcome": "collision", "positions": [[0.0, 0.39]]}]}
    sites = fs.collision_sites(run, "b")
    assert (sites["collisions"], sites["first"], sites["later"], sites["carrying"], sites["unlocated"]) == \
        (3, 1, 1, 1, 1)
    assert sites["per_task"]["T1"] == {"first": 1, "later": 1, "carrying": 1}
