"""CLI: which side of an obstacle a bundle's chunks take, from fixed states.

Usage (from model_export/):
    /usr/bin/python3 -m seam_export.side_probe --bundle bundles/bifurcation [--lib libseam_sim_c.so] \\
        [--task 0] [--ys -0.5,-0.25,-0.15,-0.1] [--xs 0,0.02,0.05,-0.02,-0.05] [--samples 64]
        [--steps 30] [--holding] [--json out.json]

A diagnostic, not an evaluation: it asks how a policy decides, which closed-loop success alone
cannot show. In the bifurcation suite the demonstrations share a straight approach to the
first obstacle, then swerve to a side picked by a fair coin. So from a state on the approach a
competent policy should sample either side (about half each); from a state that has already
moved off the axis, the side it has moved to, nearly always. A policy that still flips a coin
there lets consecutive chunks disagree and drives into the obstacle.

Contract
- Each probe point is a state (x, y, gripper 0, holding 0) of task ``task`` (0-based), or with
  ``holding`` (x, y, gripper 1, holding 1): the carry of a pick-place task, where the
  gripper is closed on the object (T6, T8 and T9 carry around their only obstacle). The
  bundle samples ``samples`` chunks there with the baseline sampler (no guidance), chunk
  noise from seeds 1000 … 1000 + samples − 1, the same for every point, and its camera
  (closed_loop.BundlePolicy: the server's pre- and post-processing).
- The lateral displacement of a chunk is the sum of its first ``steps`` unnormalized actions
  along ``lateral_dim`` (0 = dx: the approach of T1–T4 is along +y, so dx's sign is the side).
  Per point it reports ``right`` (the fraction with a positive displacement), the mean and
  mean absolute displacement (world units), the mean absolute displacement over the first K
  actions (what one executed chunk moves sideways) and a histogram over fixed bin edges.
- Prints a table; ``--json`` writes every figure. Exit status 2 without a simulator library.
"""

import os

if __name__ == "__main__":
    from .cli_env import prepare_process

    prepare_process()

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from typing import Any, Dict, List, Optional, Sequence  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from .closed_loop import BundlePolicy  # noqa: E402
from .sim_lib import SimLibrary, TopViewCamera, default_lib_path  # noqa: E402

HISTOGRAM_EDGES = (-1.0, -0.15, -0.08, -0.03, 0.03, 0.08, 0.15, 1.0)
FIRST_NOISE_SEED = 1000


def lateral_summary(actions: np.ndarray, steps: int, execute_steps: int, lateral_dim: int = 0) -> Dict[str, Any]:
    """The figures of one probe point from its unnormalized chunks [S, H, D]."""
    lateral = actions[:, :steps, lateral_dim].sum(axis=1)
    executed = actions[:, :execute_steps, lateral_dim].sum(axis=1)
    return {
        "right": float(np.mean(lateral > 0.0)),
        "mean_lateral": float(lateral.mean()),
        "mean_abs_lateral": float(np.abs(lateral).mean()),
        "mean_abs_lateral_executed": float(np.abs(executed).mean()),
        "histogram_edges": list(HISTOGRAM_EDGES),
        "histogram": np.histogram(lateral, bins=HISTOGRAM_EDGES)[0].tolist(),
    }


def probe(bundle: str, lib: str, task: int, ys: Sequence[float], xs: Sequence[float], samples: int = 64,
          steps: int = 30, lateral_dim: int = 0, holding: bool = False) -> Dict[str, Any]:
    policy = BundlePolicy(bundle)
    sim = SimLibrary(lib)
    if not 0 <= task < sim.num_tasks():
        raise ValueError(f"task must be in [0, {sim.num_tasks()}), got {task}")
    if not 1 <= steps <= policy.horizon:
        raise ValueError(f"steps must be in [1, {policy.horizon}], got {steps}")
    camera = TopViewCamera(sim, policy.manifest["image_size"]) if policy.top_view else None
    prompt = sim.task_prompt(task)
    seeds = list(range(FIRST_NOISE_SEED, FIRST_NOISE_SEED + samples))
    r = policy.real_action_dim
    points: List[Dict[str, Any]] = []
    held = 1.0 if holding else 0.0
    for y in ys:
        for x in xs:
            states = np.tile(np.array([x, y, held, held], dtype=np.float32), (samples, 1))
            # Every row is the same state, so one picture serves them all.
            images = np.repeat(camera.render([task], states[:1]), samples, axis=0) if camera is not None else None
            normalized = policy.chunks(prompt, states, seeds, None, 0.0, 0, images)
            actions = policy.action_norm.unnormalize(normalized[:, :, :r])
            points.append({"x": float(x), "y": float(y),
                           **lateral_summary(actions, steps, policy.execute_steps, lateral_dim)})
    return {"bundle": bundle, "task": task, "task_name": sim.task_name(task), "samples": samples, "steps": steps,
            "lateral_dim": lateral_dim, "holding": holding, "points": points}


def _floats(text: str) -> List[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m seam_export.side_probe", description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", required=True)
    parser.add_argument("--lib", default=None, help="libseam_sim_c.so (default: $SEAM_SIM_C_LIB or the build's)")
    parser.add_argument("--task", type=int, default=0, help="0-based task index (default 0, reach_pillar)")
    parser.add_argument("--ys", default="-0.5,-0.25,-0.15,-0.1")
    parser.add_argument("--xs", default="0,0.02,0.05,-0.02,-0.05")
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--steps", type=int, default=30, help="actions summed for the side (default 30)")
    parser.add_argument("--lateral-dim", type=int, default=0)
    parser.add_argument("--holding", action="store_true",
                        help="probe with the gripper closed on the object (a pick-place task's carry)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    lib = args.lib or default_lib_path()
    if lib is None or not os.path.isfile(lib):
        print("side_probe: no simulator library (--lib or $SEAM_SIM_C_LIB)", file=sys.stderr)
        return 2
    report = probe(args.bundle, lib, args.task, _floats(args.ys), _floats(args.xs), args.samples, args.steps,
                   args.lateral_dim, args.holding)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)
    print(f"{report['task_name']}: {args.samples} chunks per state, side = sign of the first {args.steps} "
          f"actions' summed d{'xy'[args.lateral_dim] if args.lateral_dim < 2 else args.lateral_dim}")
    print(f"{'y':>6} {'x':>7} {'right':>6} {'mean':>7} {'|mean|':>7} {'|K|':>6}  histogram {list(HISTOGRAM_EDGES)}")
    for p in report["points"]:
        print(f"{p['y']:6.2f} {p['x']:7.3f} {p['right']:6.2f} {p['mean_lateral']:7.3f} {p['mean_abs_lateral']:7.3f} "
              f"{p['mean_abs_lateral_executed']:6.3f}  {p['histogram']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
