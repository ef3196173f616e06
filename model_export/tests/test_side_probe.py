"""side_probe.py: the side statistics by hand, and a probe of the committed bundle when the simulator is built."""

import os

import numpy as np
import pytest

from seam_export.closed_loop import default_lib_path
from seam_export.side_probe import lateral_summary, probe

BUNDLE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bundles", "bifurcation")
HAVE_SIM = default_lib_path() is not None and os.path.isfile(default_lib_path() or "")


def test_lateral_summary_by_hand():
    a = np.zeros((4, 5, 3))
    a[0, :, 0] = 0.02    # +0.06 over 3 steps: right
    a[1, :, 0] = -0.02   # −0.06: left
    a[2, 0, 0] = 0.2     # +0.2, all of it in the first (executed) step
    a[3, 3:, 0] = 0.5    # past the summed steps: 0, not right
    a[:, :, 1] = 7.0     # another dim is ignored
    out = lateral_summary(a, steps=3, execute_steps=1)
    assert out["right"] == pytest.approx(0.5)
    assert out["mean_lateral"] == pytest.approx((0.06 - 0.06 + 0.2) / 4)
    assert out["mean_abs_lateral"] == pytest.approx((0.06 + 0.06 + 0.2) / 4)
    assert out["mean_abs_lateral_executed"] == pytest.approx((0.02 + 0.02 + 0.2) / 4)
    # Half-open bins [a, b): −0.06 in [−0.08, −0.03), 0 in [−0.03, 0.03), 0.06 in [0.03, 0.08),
    # 0.2 in [0.15, 1].
    assert out["histogram"] == [0, 0, 1, 1, 1, 0, 1]
    assert sum(out["histogram"]) == 4


@pytest.mark.skipif(not HAVE_SIM, reason="libseam_sim_c.so not built (set SEAM_SIM_C_LIB)")
def test_the_committed_policy_turns_the_way_it_has_moved_past_the_decision_point():
    # Just before the pillar of T1 the demos are 0.04-0.1 to one side; a state 0.05 to the
    # right must send more chunks right than the mirror state on the left.
    report = probe(BUNDLE, default_lib_path(), task=0, ys=[-0.15], xs=[0.05, -0.05], samples=16)
    right_of = {p["x"]: p["right"] for p in report["points"]}
    assert report["task_name"] == "reach_pillar" and len(report["points"]) == 2
    assert right_of[0.05] > right_of[-0.05]
    assert all(sum(p["histogram"]) == 16 for p in report["points"])


@pytest.mark.skipif(not HAVE_SIM, reason="libseam_sim_c.so not built (set SEAM_SIM_C_LIB)")
def test_the_holding_probe_reaches_the_carry_policy():
    # T8 (carry_around_box) just past its carry's decision point, object held: the chunks
    # mostly keep the side the effector is on (the committed r18, 64 chunks: 100 % right at
    # +0.06, 36 % at -0.06; r15 had 100 and 3 %).
    held = probe(BUNDLE, default_lib_path(), task=7, ys=[-0.18], xs=[0.06, -0.06], samples=16, holding=True)
    assert held["holding"] is True
    right_of = {p["x"]: p["right"] for p in held["points"]}
    assert right_of[0.06] - right_of[-0.06] >= 0.5
    empty = probe(BUNDLE, default_lib_path(), task=7, ys=[-0.18], xs=[0.06], samples=16)
    assert empty["holding"] is False
    # Different inputs reach the model: the chunks' lateral statistics differ.
    assert empty["points"][0]["mean_lateral"] != held["points"][0]["mean_lateral"]


@pytest.mark.skipif(not HAVE_SIM, reason="libseam_sim_c.so not built (set SEAM_SIM_C_LIB)")
def test_probe_refuses_a_bad_task_or_step_count():
    with pytest.raises(ValueError, match="task"):
        probe(BUNDLE, default_lib_path(), task=99, ys=[0.0], xs=[0.0], samples=1)
    with pytest.raises(ValueError, match="steps"):
        probe(BUNDLE, default_lib_path(), task=0, ys=[0.0], xs=[0.0], samples=1, steps=51)
