"""CLI: a quick closed-loop check of a trained bundle on the bifurcation simulator.

Usage (from model_export/):
    /usr/bin/python3 -m seam_export.closed_loop --bundle bundles/bifurcation \\
        [--lib libseam_sim_c.so] [--episodes-per-task 50] [--tasks 0,3]
        [--methods baseline,seam] [--lambda 0.1] [--window 20] [--json out.json]

A development check, not the official evaluation (that is ``seam-eval`` through the gRPC
server). It runs the bundle's TorchScript modules in-process with the reference sampler.

Contract
- The simulator is libseam_sim_c.so (tools/sim/sim_c_api.h) through ctypes; ``--lib``
  defaults to $SEAM_SIM_C_LIB, then $SEAM_BUILD_DIR (default: the repository's build/)
  /tools/sim/libseam_sim_c.so, then the path named in /tmp/seam_demos/LIB_PATH.
- Each observation is preprocessed as the server does it (prompt.py): state quantile-
  normalized with the manifest's stats and discretized into the π0.5 prompt; the camera is
  the simulator's top view (sim_lib.TopViewCamera) when the bundle was trained with it
  (train_config.json's args.camera == "top-view"), else masked (pixels −1). A chunk is sampled with reference_sampler.sample (N =
  default_num_steps Euler steps), its real dims unnormalized with the action stats, and its
  first K = default_execute_steps actions are executed (fewer if the episode ends first).
- Episode e of task k starts from seed ``seed_base + e`` (the simulator's jitter), far from
  the demos' hashed seeds. The initial noise of chunk c is row_noise(seed) with seed =
  hash of (task, e, c): the same for every method, so methods differ only by guidance.
- Methods: ``baseline`` (no guidance) and ``seam`` (VLS with λ, M, all real dims; the tail
  is the previous chunk's normalized real dims from row K on; nothing to guide on the
  first chunk of an episode).
- Reports per method and task: success % and failure counts by status, and the smoothness
  metrics on the executed actions (robot units, real dims), pooled over the task's episodes
  and then averaged over tasks with equal weight, as cross-chunk-methods.md defines them:
  j_t = ‖a_{t+1} − 2a_t + a_{t−1}‖, B = {t : t mod K = 0, t > 0} among the valid centres
  1 ≤ t ≤ T − 2, I the other centres; BJ, IJ, CD = mean ‖a_t − a_{t−1}‖ over B, AV_b =
  population variance of j over B. Prints a table; ``--json`` also writes every figure.
- Episodes of one task run as one batch; ``torch.set_num_threads(1)`` (see cli_env).
"""

import os

if __name__ == "__main__":
    from .cli_env import prepare_process

    prepare_process()

import argparse  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from typing import Any, Dict, List, Optional, Sequence  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from .manifest import load_manifest, validate_manifest  # noqa: E402
from .noise import batch_noise  # noqa: E402
from .prompt import PromptEncoder, QuantileNormalizer  # noqa: E402
from .reference_sampler import VLSParams, sample  # noqa: E402
from .sim_lib import STATUS_RUNNING, SimEpisode, SimLibrary, TopViewCamera, default_lib_path  # noqa: E402

METHODS = ("baseline", "seam")


def chunk_seed(task: int, episode: int, chunk: int) -> int:
    digest = hashlib.sha256(f"closed_loop/{task}/{episode}/{chunk}".encode()).digest()
    return int.from_bytes(digest[:7], "little")  # < 2^56: a valid torch manual_seed


@dataclass
class Smoothness:
    """Pooled jerk statistics of one task's episodes (see the module contract)."""

    execute_steps: int
    boundary: List[float] = field(default_factory=list)
    interior: List[float] = field(default_factory=list)
    boundary_step: List[float] = field(default_factory=list)

    def add(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, dtype=np.float64)
        for t in range(1, a.shape[0] - 1):
            j = float(np.linalg.norm(a[t + 1] - 2.0 * a[t] + a[t - 1]))
            if t % self.execute_steps == 0:
                self.boundary.append(j)
                self.boundary_step.append(float(np.linalg.norm(a[t] - a[t - 1])))
            else:
                self.interior.append(j)

    def summary(self) -> Dict[str, float]:
        def mean(v: List[float]) -> float:
            return float(np.mean(v)) if v else 0.0

        return {
            "BJ": mean(self.boundary),
            "IJ": mean(self.interior),
            "CD": mean(self.boundary_step),
            "AV_b": float(np.var(self.boundary)) if self.boundary else 0.0,
            "boundary_count": len(self.boundary),
            "interior_count": len(self.interior),
        }


class BundlePolicy:
    """A bundle's TorchScript modules plus the server's pre- and post-processing."""

    def __init__(self, bundle: str):
        self.manifest = load_manifest(bundle)
        validate_manifest(self.manifest, bundle)
        m = self.manifest
        self.prefix = torch.jit.load(os.path.join(bundle, m["files"]["prefix"]["path"]))
        self.expert = torch.jit.load(os.path.join(bundle, m["files"]["expert"]["path"]))
        norm = m["normalization"]
        self.state_norm = QuantileNormalizer.from_manifest(norm, "state")
        self.action_norm = QuantileNormalizer.from_manifest(norm, "actions")
        self.encoder = PromptEncoder(m["max_tokens"], m["state_input"])
        self.horizon, self.action_dim = m["horizon"], m["action_dim"]
        self.real_action_dim = m["real_action_dim"]
        self.num_steps = m["default_num_steps"]
        self.execute_steps = m["default_execute_steps"]
        train_config = os.path.join(bundle, "train_config.json")
        camera = None
        if os.path.isfile(train_config):
            with open(train_config) as f:
                camera = json.load(f).get("args", {}).get("camera")
        self.top_view = camera == "top-view"

    def chunks(self, prompt: str, states: np.ndarray, seeds: Sequence[int],
               tails: Optional[List[Optional[np.ndarray]]], lam: float, window: int,
               images: Optional[np.ndarray] = None) -> np.ndarray:
        """Normalized chunks [B, H, action_dim] for B states; rows with a tail get VLS.
        ``images``: uint8 [B, S, S, 3] top views for the first camera, or None (masked)."""
        m = self.manifest
        b = states.shape[0]
        tokens = np.zeros((b, m["max_tokens"]), dtype=np.int64)
        mask = np.zeros((b, m["max_tokens"]), dtype=bool)
        normalized = self.state_norm.normalize(states)
        for i in range(b):
            tokens[i], mask[i], _ = self.encoder.encode(prompt, normalized[i])
        s = m["image_size"]
        pixels = torch.full((b, len(m["cameras"]), 3, s, s), -1.0)
        image_mask = torch.zeros(b, len(m["cameras"]), dtype=torch.bool)
        if images is not None:
            pixels[:, :1] = TopViewCamera.model_pixels(images)
            image_mask[:, 0] = True
        with torch.no_grad():
            K, V, prefix_mask = self.prefix(pixels, image_mask, torch.from_numpy(tokens), torch.from_numpy(mask))
        noise = batch_noise(seeds, self.horizon, self.action_dim)
        return sample_rows(self.expert, K, V, prefix_mask, noise, self.num_steps, tails, lam, window)


def sample_rows(expert, K: torch.Tensor, V: torch.Tensor, prefix_mask: torch.Tensor, noise: torch.Tensor,
                num_steps: int, tails: Optional[List[Optional[np.ndarray]]], lam: float, window: int) -> np.ndarray:
    """Chunks [B, H, D] of the rows of one prefix cache: the rows with a tail under VLS (λ, M,
    all real dims), the others plain; each row's result depends only on that row."""
    b = noise.shape[0]
    guided = [i for i in range(b) if tails is not None and tails[i] is not None]
    out = torch.empty(noise.shape)
    plain = [i for i in range(b) if i not in set(guided)]
    with torch.no_grad():
        for rows, use_vls in ((plain, False), (guided, True)):
            if not rows:
                continue
            idx = torch.tensor(rows, dtype=torch.int64)
            vls = None
            if use_vls:
                assert tails is not None
                tail = torch.from_numpy(np.stack([tails[i] for i in rows]))
                vls = VLSParams(lam=lam, window=window, tail=tail)
            out[idx] = sample(expert, K.index_select(1, idx), V.index_select(1, idx),
                              prefix_mask.index_select(0, idx), noise.index_select(0, idx), num_steps, vls)
    return out.numpy()


def run_task(policy: BundlePolicy, sim: SimLibrary, task: int, episodes: int, seed_base: int, method: str,
             lam: float, window: int) -> Dict[str, Any]:
    prompt = sim.task_prompt(task)
    k, r = policy.execute_steps, policy.real_action_dim
    envs = [SimEpisode(sim, task, seed_base + e) for e in range(episodes)]
    camera = TopViewCamera(sim, policy.manifest["image_size"]) if policy.top_view else None
    executed: List[List[np.ndarray]] = [[] for _ in envs]
    tails: List[Optional[np.ndarray]] = [None] * episodes
    chunk_index = [0] * episodes
    while True:
        live = [e for e, env in enumerate(envs) if env.status == STATUS_RUNNING]
        if not live:
            break
        states = np.stack([envs[e].state() for e in live])
        seeds = [chunk_seed(task, e, chunk_index[e]) for e in live]
        use_tails = [tails[e] for e in live] if method == "seam" else None
        images = camera.render([task] * len(live), states) if camera is not None else None
        normalized = policy.chunks(prompt, states, seeds, use_tails, lam, window, images)
        actions = policy.action_norm.unnormalize(normalized[:, :, :r])
        for row, e in enumerate(live):
            chunk_index[e] += 1
            tails[e] = normalized[row, k:, :r].copy()
            for h in range(k):
                executed[e].append(actions[row, h])
                if envs[e].step(actions[row, h]) != STATUS_RUNNING:
                    break
    statuses = [sim.status_name(env.status) for env in envs]
    for env in envs:
        env.close()
    smooth = Smoothness(k)
    for acts in executed:
        smooth.add(np.stack(acts))
    counts: Dict[str, int] = {}
    for s in statuses:
        counts[s] = counts.get(s, 0) + 1
    result: Dict[str, Any] = {
        "task": task,
        "name": sim.task_name(task),
        "episodes": episodes,
        "success_pct": 100.0 * counts.get("success", 0) / episodes,
        "outcomes": counts,
        "steps": [len(a) for a in executed],
    }
    result.update(smooth.summary())
    return result


def evaluate(bundle: str, lib: str, episodes: int, tasks: Optional[Sequence[int]] = None,
             methods: Sequence[str] = ("baseline",), lam: float = 0.1, window: int = 20,
             seed_base: int = 1_000_000, log=print) -> Dict[str, Any]:
    policy = BundlePolicy(bundle)
    sim = SimLibrary(lib)
    task_ids = list(range(sim.num_tasks())) if tasks is None else list(tasks)
    report: Dict[str, Any] = {"bundle": bundle, "episodes_per_task": episodes, "seed_base": seed_base,
                              "lambda": lam, "window": window, "methods": {}}
    for method in methods:
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        per_task = []
        for task in task_ids:
            t0 = time.perf_counter()
            res = run_task(policy, sim, task, episodes, seed_base, method, lam, window)
            per_task.append(res)
            log(f"[closed_loop] {method} T{task + 1} {res['name']}: success {res['success_pct']:.0f}% "
                f"{res['outcomes']} BJ {res['BJ']:.5f} IJ {res['IJ']:.5f} ({time.perf_counter() - t0:.1f}s)")
        avg = {key: float(np.mean([r[key] for r in per_task])) for key in ("success_pct", "BJ", "IJ", "CD", "AV_b")}
        avg["BJ_over_IJ"] = avg["BJ"] / avg["IJ"] if avg["IJ"] > 0 else float("inf")
        report["methods"][method] = dict(avg, per_task=per_task)
    return report


def _print_table(report: Dict[str, Any]) -> None:
    print(f"{'method':<9} {'success %':>9} {'BJ':>9} {'IJ':>9} {'BJ/IJ':>6} {'CD':>9} {'AV_b':>10}")
    for method, r in report["methods"].items():
        print(f"{method:<9} {r['success_pct']:9.1f} {r['BJ']:9.5f} {r['IJ']:9.5f} {r['BJ_over_IJ']:6.2f} "
              f"{r['CD']:9.5f} {r['AV_b']:10.3e}")
    first = next(iter(report["methods"].values()))["per_task"]
    print("success % per task: " + " ".join(f"{'T' + str(t['task'] + 1):>4}" for t in first))
    for method, r in report["methods"].items():
        print(f"  {method:<17}" + " ".join(f"{t['success_pct']:4.0f}" for t in r["per_task"]))


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m seam_export.closed_loop", description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", required=True)
    parser.add_argument("--lib", default=None, help="libseam_sim_c.so (default: $SEAM_SIM_C_LIB or LIB_PATH)")
    parser.add_argument("--episodes-per-task", type=int, default=50)
    parser.add_argument("--tasks", default="all", help="all, or 0-based indices: 0,3")
    parser.add_argument("--methods", default="baseline")
    parser.add_argument("--lambda", dest="lam", type=float, default=0.1)
    parser.add_argument("--window", type=int, default=20)
    parser.add_argument("--seed-base", type=int, default=1_000_000)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    lib = args.lib or default_lib_path()
    if lib is None:
        print("closed_loop: no simulator library (--lib, $SEAM_SIM_C_LIB or /tmp/seam_demos/LIB_PATH)",
              file=sys.stderr)
        return 2
    tasks = None if args.tasks == "all" else [int(t) for t in args.tasks.split(",")]
    report = evaluate(args.bundle, lib, args.episodes_per_task, tasks, args.methods.split(","), args.lam,
                      args.window, args.seed_base)
    _print_table(report)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
