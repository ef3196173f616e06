"""Demonstrations of the bifurcation suite: loading, validation, statistics, training chunks.

Contract
- ``load_demos(path)`` reads a ``seam-demos/1`` JSON file (written by ``seam-demos``,
  tools/sim) and returns a ``DemoSet``; any violation of the format raises ``ValueError``
  naming the field, e.g. ``episodes[12].actions[3]``. The format:
    {"format": "seam-demos/1", "generator": {...}, "state_names": [...], "action_names": [...],
     "dim_groups": {"position": [0, 1], ...},
     "tasks": [{"index", "name", "prompt", "kind", "max_steps", "num_routes"}, ...],
     "episodes": [{"task", "seed", "routes", "outcome", "states", "actions"}, ...]}
  ``tasks[i].index`` must be i. ``states[t]`` is observed before ``actions[t]``; an episode
  has T ≥ 1 actions and T or T + 1 states (a trailing final state is accepted and unused).
  Every number must be finite. An episode may carry ``perturbations`` (T rows: the pushes
  added to its executed moves, DEMO_FORMAT.md); they are kept on ``DemoEpisode``.
- ``DemoSet.training_episodes()`` are the episodes whose outcome is "success" (a scripted
  demo that failed its own replay teaches nothing the policy should copy).
- ``norm_stats(demos)`` gives the quantile statistics of the training episodes: q01 / q99
  per dim of every state row and every action row (numpy's linear quantiles in float64,
  stored as float32 values). A dim whose quantiles coincide (a rarely used dim, e.g. the
  gripper delta that is nonzero only at grasp and release) would normalize its rare values
  to about ±1e6, so it falls back to the dim's min / max, and a dim that is constant in the
  data to value ∓ 1 (``fallbacks`` records which dims did).
- Training chunks (``ChunkSampler``): one sample per (episode, t), t < T, except in a disturbed
  episode the starts whose chunk holds a pushed step (``DemoEpisode.clean_starts``): so a
  kicked demo teaches the planner's recovery from the state the kick left, never the kick.
  A task left without samples is dropped; none at all raises ``ValueError``. Its chunk is
  ``actions[t : t + H]``; rows past the episode's end are zero deltas, i.e. the robot
  stands still with its gripper as it is, which is what a finished episode looks like to the
  robot. The chunk is normalized with the action stats (so a zero delta is generally not a
  zero in model space) and padded with zeros from ``real_action_dim`` to ``action_dim``.
  ``sample(batch, generator)`` draws a task uniformly, then a step of that task uniformly
  (so long tasks do not crowd out short ones), using only the given torch generator.
"""

import json
import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

FORMAT = "seam-demos/1"
TASK_KINDS = ("reach", "pick_place")


@dataclass(frozen=True)
class TaskInfo:
    index: int
    name: str
    prompt: str
    kind: str
    max_steps: int
    num_routes: int


@dataclass
class DemoEpisode:
    task: int
    seed: int
    routes: List[int]
    outcome: str
    states: np.ndarray  # [T, state_dim] float32, states[t] observed before actions[t]
    actions: np.ndarray  # [T, action_dim] float32
    # [T, action_dim] float32 pushes added to the executed moves (a disturbed demo), or None
    perturbations: Optional[np.ndarray] = None

    def clean_starts(self, horizon: int) -> np.ndarray:
        """The steps t whose chunk actions[t : t + horizon] contains no pushed step. A chunk's
        labels after a push answer a disturbance its first state cannot foresee, so they would
        teach a spread of corrections rather than the planner's plan (docs/benchmark-history.md, runs r12–r13)."""
        t_all = np.arange(self.length)
        if self.perturbations is None:
            return t_all
        pushed = np.flatnonzero(np.any(self.perturbations != 0.0, axis=1))
        if pushed.size == 0:
            return t_all
        # The first pushed step at or after t; the chunk is clean if it lies beyond the horizon.
        nxt = np.searchsorted(pushed, t_all)
        first_push = np.where(nxt < pushed.size, pushed[np.minimum(nxt, pushed.size - 1)], np.iinfo(np.int64).max)
        return t_all[first_push >= t_all + horizon]

    @property
    def length(self) -> int:
        return int(self.actions.shape[0])


@dataclass
class DemoSet:
    generator: Dict[str, Any]
    state_names: List[str]
    action_names: List[str]
    dim_groups: Dict[str, List[int]]
    tasks: List[TaskInfo]
    episodes: List[DemoEpisode]

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def action_dim(self) -> int:
        return len(self.action_names)

    def training_episodes(self) -> List[DemoEpisode]:
        return [e for e in self.episodes if e.outcome == "success"]


@dataclass
class NormStats:
    state_q01: List[float]
    state_q99: List[float]
    action_q01: List[float]
    action_q99: List[float]
    fallbacks: Dict[str, List[str]] = field(default_factory=dict)  # "state"/"actions" -> notes

    def manifest_entry(self) -> Dict[str, Any]:
        """The manifest's ``normalization`` object."""
        return {
            "mode": "quantile",
            "state": {"q01": list(self.state_q01), "q99": list(self.state_q99)},
            "actions": {"q01": list(self.action_q01), "q99": list(self.action_q99)},
        }


def _fail(where: str, what: str) -> None:
    raise ValueError(f"demos: {where} {what}")


def _require(obj: Dict[str, Any], key: str, where: str, kind: type) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        _fail(f"{where}.{key}" if where else key, "is missing")
    value = obj[key]
    if kind is int and isinstance(value, bool):
        _fail(f"{where}.{key}" if where else key, "must be an integer")
    if not isinstance(value, kind):
        _fail(f"{where}.{key}" if where else key, f"must be a {kind.__name__}")
    return value


def _matrix(rows: Any, width: int, where: str) -> np.ndarray:
    if not isinstance(rows, list):
        _fail(where, "must be a list of rows")
    # Fast path (a demo file has ~10^6 numbers): numpy checks shape and finiteness; only a
    # failure walks the rows to name the bad one. Booleans would convert silently, so they
    # are looked for explicitly.
    try:
        values = np.asarray(rows, dtype=np.float64)
        if (
            values.shape == (len(rows), width)
            and bool(np.isfinite(values).all())
            and not any(type(v) is bool for row in rows for v in row)
        ):
            return values.astype(np.float32)
    except (ValueError, TypeError):
        pass
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != width:
            _fail(f"{where}[{i}]", f"must be a list of {width} numbers")
        for v in row:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                _fail(f"{where}[{i}]", f"must hold finite numbers, got {v!r}")
    return np.asarray(rows, dtype=np.float64).astype(np.float32).reshape(len(rows), width)


def _names(doc: Dict[str, Any], key: str) -> List[str]:
    names = _require(doc, key, "", list)
    if not names or not all(isinstance(n, str) for n in names):
        _fail(key, "must be a non-empty list of strings")
    return list(names)


def parse_demos(doc: Any) -> DemoSet:
    """Validate a decoded demo document (see the module contract)."""
    if not isinstance(doc, dict):
        _fail("document", "must be a JSON object")
    if doc.get("format") != FORMAT:
        _fail("format", f"must be {FORMAT!r}, got {doc.get('format')!r}")
    generator = _require(doc, "generator", "", dict)
    state_names = _names(doc, "state_names")
    action_names = _names(doc, "action_names")
    groups_doc = _require(doc, "dim_groups", "", dict)
    dim_groups: Dict[str, List[int]] = {}
    for group, dims in groups_doc.items():
        if (
            not isinstance(dims, list)
            or not dims
            or any(isinstance(d, bool) or not isinstance(d, int) or not 0 <= d < len(action_names) for d in dims)
        ):
            _fail(f"dim_groups.{group}", f"must list action dims in [0, {len(action_names)})")
        dim_groups[group] = list(dims)

    tasks: List[TaskInfo] = []
    for i, t in enumerate(_require(doc, "tasks", "", list)):
        where = f"tasks[{i}]"
        index = _require(t, "index", where, int)
        if index != i:
            _fail(f"{where}.index", f"must be {i}, got {index}")
        kind = _require(t, "kind", where, str)
        if kind not in TASK_KINDS:
            _fail(f"{where}.kind", f"must be one of {TASK_KINDS}, got {kind!r}")
        max_steps = _require(t, "max_steps", where, int)
        num_routes = _require(t, "num_routes", where, int)
        if max_steps < 1 or num_routes < 1:
            _fail(where, "needs max_steps >= 1 and num_routes >= 1")
        tasks.append(
            TaskInfo(index, _require(t, "name", where, str), _require(t, "prompt", where, str), kind, max_steps,
                     num_routes)
        )
    if not tasks:
        _fail("tasks", "must not be empty")

    episodes: List[DemoEpisode] = []
    for i, e in enumerate(_require(doc, "episodes", "", list)):
        where = f"episodes[{i}]"
        task = _require(e, "task", where, int)
        if not 0 <= task < len(tasks):
            _fail(f"{where}.task", f"must index tasks (0..{len(tasks) - 1}), got {task}")
        seed = _require(e, "seed", where, int)
        routes = _require(e, "routes", where, list)
        if any(isinstance(r, bool) or not isinstance(r, int) for r in routes):
            _fail(f"{where}.routes", "must be a list of integers")
        outcome = _require(e, "outcome", where, str)
        actions = _matrix(_require(e, "actions", where, list), len(action_names), f"{where}.actions")
        states = _matrix(_require(e, "states", where, list), len(state_names), f"{where}.states")
        n = actions.shape[0]
        if n < 1:
            _fail(f"{where}.actions", "must hold at least one action")
        if states.shape[0] not in (n, n + 1):
            _fail(f"{where}.states", f"must hold {n} or {n + 1} rows for {n} actions, got {states.shape[0]}")
        perturbations = None
        if "perturbations" in e:
            perturbations = _matrix(e["perturbations"], len(action_names), f"{where}.perturbations")
            if perturbations.shape[0] != n:
                _fail(f"{where}.perturbations", f"must hold {n} rows, one per action, got {perturbations.shape[0]}")
        episodes.append(DemoEpisode(task, seed, list(routes), outcome, states[:n].copy(), actions, perturbations))
    if not episodes:
        _fail("episodes", "must not be empty")
    return DemoSet(generator, state_names, action_names, dim_groups, tasks, episodes)


def load_demos(path: str) -> DemoSet:
    with open(path) as f:
        try:
            doc = json.load(f)
        except json.JSONDecodeError as err:
            raise ValueError(f"demos: {path} is not valid JSON ({err})") from None
    return parse_demos(doc)


# ----------------------------------------------------------------------------- statistics


def robust_quantiles(data: np.ndarray, names: Sequence[str]) -> Tuple[List[float], List[float], List[str]]:
    """(q01, q99, notes) per column of data [N, dims], with the coincident-quantile guard."""
    values = np.asarray(data, dtype=np.float64)
    q01 = np.quantile(values, 0.01, axis=0)
    q99 = np.quantile(values, 0.99, axis=0)
    notes: List[str] = []
    lo_out: List[float] = []
    hi_out: List[float] = []
    for d in range(values.shape[1]):
        lo, hi = float(np.float32(q01[d])), float(np.float32(q99[d]))
        if not hi > lo:
            lo, hi = float(np.float32(values[:, d].min())), float(np.float32(values[:, d].max()))
            if hi > lo:
                notes.append(f"{names[d]}: q01 == q99, using min/max")
            else:
                lo, hi = float(np.float32(lo - 1.0)), float(np.float32(lo + 1.0))
                notes.append(f"{names[d]}: constant, using value -/+ 1")
        lo_out.append(lo)
        hi_out.append(hi)
    return lo_out, hi_out, notes


# The bifurcation simulator's workspace per state name (tools/sim/bifurcation_sim.h): the
# effector lives in the square [−1, 1]², the gripper opening and the holding flag in [0, 1].
WORKSPACE_BOUNDS: Dict[str, Tuple[float, float]] = {
    "x": (-1.0, 1.0), "y": (-1.0, 1.0), "gripper": (0.0, 1.0), "holding": (0.0, 1.0)}
STATE_BOUNDS = ("demos", "workspace")


def norm_stats(demos: DemoSet, state_bounds: str = "demos") -> NormStats:
    """The demos' quantile stats; with ``state_bounds`` "workspace" the state's q01 / q99 are the
    simulator's workspace instead (WORKSPACE_BOUNDS, by state name), so a state the policy can
    reach never saturates a state bin. Demo quantiles clip the goals' ends: with them about half
    of T5's and T9's last 15 steps fell into bin 0 or 255 (issue 19). Actions keep the demos'
    quantiles either way."""
    if state_bounds not in STATE_BOUNDS:
        raise ValueError(f"state_bounds must be one of {STATE_BOUNDS}, got {state_bounds!r}")
    episodes = demos.training_episodes()
    if not episodes:
        raise ValueError("demos: no successful episode to compute statistics from")
    states = np.concatenate([e.states for e in episodes], axis=0)
    actions = np.concatenate([e.actions for e in episodes], axis=0)
    s_lo, s_hi, s_notes = robust_quantiles(states, demos.state_names)
    if state_bounds == "workspace":
        missing = [n for n in demos.state_names if n not in WORKSPACE_BOUNDS]
        if missing:
            raise ValueError(f"demos: state_names {missing} have no workspace bounds (known: {sorted(WORKSPACE_BOUNDS)})")
        s_lo = [WORKSPACE_BOUNDS[n][0] for n in demos.state_names]
        s_hi = [WORKSPACE_BOUNDS[n][1] for n in demos.state_names]
        s_notes = []
    a_lo, a_hi, a_notes = robust_quantiles(actions, demos.action_names)
    fallbacks = {k: v for k, v in (("state", s_notes), ("actions", a_notes)) if v}
    return NormStats(s_lo, s_hi, a_lo, a_hi, fallbacks)


# ----------------------------------------------------------------------------- chunks


def padded_chunk(actions: np.ndarray, t: int, horizon: int) -> np.ndarray:
    """actions[t : t + horizon] in robot units, zero deltas after the episode's end."""
    chunk = np.zeros((horizon, actions.shape[1]), dtype=np.float32)
    part = actions[t : t + horizon]
    chunk[: part.shape[0]] = part
    return chunk


class ChunkSampler:
    """Training samples (state, normalized chunk) drawn task-balanced from the demos."""

    def __init__(self, demos: DemoSet, stats: NormStats, horizon: int, action_dim: int,
                 episodes: Optional[List[DemoEpisode]] = None):
        # Imported here so the statistics above stay usable without torch.
        from .prompt import QuantileNormalizer

        if action_dim < demos.action_dim:
            raise ValueError(f"action_dim {action_dim} < the demos' {demos.action_dim} action dims")
        self.horizon = horizon
        self.action_dim = action_dim
        self.real_action_dim = demos.action_dim
        self.episodes = demos.training_episodes() if episodes is None else episodes
        self.prompts = [t.prompt for t in demos.tasks]
        state_norm = QuantileNormalizer(stats.state_q01, stats.state_q99)
        action_norm = QuantileNormalizer(stats.action_q01, stats.action_q99)
        # Per episode: raw states, and normalized actions followed by H normalized zero deltas,
        # so every chunk is one slice.
        self.states: List[np.ndarray] = []
        self.normalized_states: List[np.ndarray] = []
        self.normalized_actions: List[np.ndarray] = []
        for e in self.episodes:
            self.states.append(e.states)
            self.normalized_states.append(state_norm.normalize(e.states))
            padded = np.concatenate([e.actions, np.zeros((horizon, e.actions.shape[1]), np.float32)], axis=0)
            self.normalized_actions.append(action_norm.normalize(padded))
        by_task: Dict[int, List[Tuple[int, int]]] = {}
        for i, e in enumerate(self.episodes):
            by_task.setdefault(e.task, []).extend((i, int(t)) for t in e.clean_starts(horizon))
        by_task = {task: pairs for task, pairs in by_task.items() if pairs}
        self.task_ids = sorted(by_task)
        self.index = {task: np.asarray(pairs, dtype=np.int64) for task, pairs in by_task.items()}
        if not self.task_ids:
            raise ValueError("demos: no training samples")

    @property
    def num_samples(self) -> int:
        return int(sum(v.shape[0] for v in self.index.values()))

    def chunk(self, episode: int, t: int) -> np.ndarray:
        """Normalized chunk [H, action_dim] (real dims, then zero padding)."""
        out = np.zeros((self.horizon, self.action_dim), dtype=np.float32)
        out[:, : self.real_action_dim] = self.normalized_actions[episode][t : t + self.horizon]
        return out

    def sample(self, batch: int, generator) -> Tuple[List[str], np.ndarray, np.ndarray]:
        """(prompts [B], normalized states [B, state_dim], normalized chunks [B, H, action_dim])."""
        b = self.sample_batch(batch, generator)
        return b.prompts, b.states, b.chunks

    def sample_batch(self, batch: int, generator) -> "TrainBatch":
        """One batch with what a camera needs besides: each sample's task and raw state
        (the same draws as ``sample`` for the same generator state)."""
        import torch

        task_pick = torch.randint(len(self.task_ids), (batch,), generator=generator).tolist()
        unit = torch.rand(batch, generator=generator, dtype=torch.float64).tolist()
        out = TrainBatch([], [], [], [], [])
        for k, u in zip(task_pick, unit):
            task = self.task_ids[k]
            pairs = self.index[task]
            episode, t = (int(v) for v in pairs[min(int(u * pairs.shape[0]), pairs.shape[0] - 1)])
            out.prompts.append(self.prompts[task])
            out.states.append(self.normalized_states[episode][t])
            out.chunks.append(self.chunk(episode, t))
            out.tasks.append(task)
            out.raw_states.append(self.states[episode][t])
        out.states, out.chunks, out.raw_states = np.stack(out.states), np.stack(out.chunks), np.stack(out.raw_states)
        return out


@dataclass
class TrainBatch:
    """A ChunkSampler batch: prompts [B], normalized states [B, S], normalized chunks
    [B, H, action_dim], task indices [B] and raw (robot-unit) states [B, S]."""

    prompts: List[str]
    states: Any
    chunks: Any
    tasks: List[int]
    raw_states: Any
