"""closed_loop.py: the smoothness metrics by hand, and a short rollout when the simulator is built."""

import os

import numpy as np
import pytest

from seam_export.closed_loop import Smoothness, chunk_seed, default_lib_path, evaluate

BUNDLE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bundles", "bifurcation")


def test_smoothness_by_hand():
    # K = 2: valid centres t = 1..4, boundaries {2, 4}, interior {1, 3}.
    a = np.array([[0.0], [0.0], [1.0], [1.0], [1.0], [3.0]])
    s = Smoothness(execute_steps=2)
    s.add(a)
    out = s.summary()
    assert out["BJ"] == pytest.approx(1.5)  # j_2 = 1, j_4 = 2
    assert out["IJ"] == pytest.approx(0.5)  # j_1 = 1, j_3 = 0
    assert out["CD"] == pytest.approx(0.5)  # |a_2 - a_1| = 1, |a_4 - a_3| = 0
    assert out["AV_b"] == pytest.approx(0.25)
    assert (out["boundary_count"], out["interior_count"]) == (2, 2)


def test_smoothness_pools_episodes_and_uses_the_euclidean_norm():
    s = Smoothness(execute_steps=10)
    s.add(np.zeros((2, 3)))  # too short: no valid centre
    assert s.summary()["boundary_count"] == 0 and s.summary()["BJ"] == 0.0
    a = np.zeros((12, 2))
    a[11] = [3.0, 4.0]  # j_10 = ‖a_11 − 2a_10 + a_9‖ = 5, at a boundary
    s.add(a)
    out = s.summary()
    assert out["BJ"] == pytest.approx(5.0) and out["IJ"] == 0.0 and out["interior_count"] == 9


def test_chunk_seeds_are_distinct_and_valid():
    seeds = {chunk_seed(t, e, c) for t in range(3) for e in range(20) for c in range(20)}
    assert len(seeds) == 1200 and max(seeds) < 2**56


@pytest.mark.skipif(default_lib_path() is None or not os.path.isfile(default_lib_path() or ""),
                    reason="libseam_sim_c.so not built (set SEAM_SIM_C_LIB)")
def test_short_rollout_on_the_committed_bundle():
    report = evaluate(BUNDLE, default_lib_path(), episodes=2, tasks=[0], methods=("baseline", "seam"),
                      log=lambda _m: None)
    for method in ("baseline", "seam"):
        task = report["methods"][method]["per_task"][0]
        assert task["episodes"] == 2 and sum(task["outcomes"].values()) == 2
        assert all(steps >= 1 for steps in task["steps"])
    assert report["methods"]["baseline"]["per_task"][0]["name"] == "reach_pillar"
