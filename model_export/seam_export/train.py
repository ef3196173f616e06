"""CLI: train a π0.5-architecture policy on seam-demos with flow matching, then export it.

Usage (from model_export/):
    /usr/bin/python3 -m seam_export.train --demos /tmp/seam_demos/demos.json \\
        --out bundles/bifurcation [--config bifurcation] [--seed 0] [--steps N] [--batch B]
        [--draws D] [--lr LR] [--prefix-steps N1] [--prefix-batch B1] [--prefix-lr LR1]
        [--threads 1] [--log-every 25] [--holdout 0.05] [--camera top-view|none] [--sim-lib PATH]
        [--state-bounds demos|workspace] [--autocast none|bf16]
        [--checkpoint-dir DIR [--checkpoint-every N] [--snapshot-every N] [--resume]]

Contract
- Two stages. Stage 1 (``prefix_steps`` > 0), prefix pre-training: π0.5 starts from a
  pretrained VLM that can read its prompt, ours from random weights. Trained by flow
  matching alone, the prefix LM does not learn to read the state's digits within the CPU
  budget (a 400-step run ignored the state entirely), so first the prefix alone learns to
  read them: a training-only PromptReadout (learned queries attending over each layer's
  K/V cache, as the action tokens do, then a linear map) regresses the state the prompt
  encodes (each value's bin centre, in [−1, 1]), MSE over the state dims. The readout is
  discarded; nothing of it is exported. Stage 2 (``steps``), the policy's objective:
- Objective (the seed's flow matching, in BUNDLE_FORMAT.md's time convention): x0 is the
  normalized action chunk (demos.ChunkSampler; zero deltas past the episode's end, zeros
  from real_action_dim to action_dim), ε ~ N(0, I), t = 0.001 + 0.999·u^(2/3) with
  u ~ U(0, 1), i.e. Beta(1.5, 1) by its inverse CDF (π0/openpi's schedule, favouring t near
  1, the noisy end), x_t = (1 − t)·x0 + t·ε, loss = mean over the real dims of
  (v(x_t, t) − (ε − x0))². v comes from the same PrefixModule and ExpertModule the bundle
  exports (eager), so gradients flow through the prefix LM and the expert. Each step runs
  the prefix once for ``batch`` observations and the expert on ``draws`` (t, ε) pairs per
  observation (the K/V cache is repeated), amortizing the prefix pass.
- The camera (``camera``): "top-view" (the default) renders each sample's task and raw
  state with the simulator's own top-view camera (tools/sim/top_view.h through
  sim_lib.TopViewCamera, the bytes seam-eval sends) at the model's image size, scaled as
  the server scales an image it need not resize; "none" masks it (pixels −1, image_mask
  false), as the server does for a request without images. Why a camera: the prompt's
  state bins are read by a randomly initialised LM only to a few bins (about 0.03 world
  units), too coarse for the policy to see which side of an obstacle it has committed
  to; the picture's Gaussian effector is readable below a pixel. Prompts go through
  prompt.PromptEncoder, the Python twin of the server's preprocessing.
- Initialisation: pi05.init_weights(seed); with state_input "state_tokens" the 256 state-bin
  rows of the token embedding are then overwritten by ``init_state_token_embeddings`` (smooth
  Fourier features of each bin's centre), so the LM starts out knowing their order.
- Optimizer: AdamW (β = 0.9, 0.95; weight decay on matrices only), a fresh one per stage,
  linear warm-up then cosine decay to ``min_lr_ratio``·lr, gradient-norm clipping. A fixed number of steps, not
  a time limit, so a run is a function of its arguments: with the same seed, data, thread
  settings and torch build it reproduces the same weights. All randomness comes from
  generators seeded from ``seed`` (init: pi05.init_weights(seed); batches, t and ε: their
  own generators).
- State bounds (``state_bounds``): the demos' q01 / q99 (default), or the simulator's
  workspace (demos.WORKSPACE_BOUNDS), so that no reachable state saturates a bin.
- Compute dtype (``autocast``): "bf16" runs the training passes under torch.autocast to
  bfloat16 (oneDNN's bf16 matmuls are several times faster than OpenBLAS's fp32 on this CPU);
  master weights, optimizer state, held-out losses and the exported bundle stay float32.
- Checkpoints (``checkpoint_dir``, flow stage only): every ``checkpoint_every`` steps
  checkpoint.pt holds the parameters, optimizer, EMA, both generators' states, the stage's
  wall time and the log so far; ``resume`` continues from it, and the weights are then the
  same bit for bit as an uninterrupted run's (same threads and torch build). A checkpoint
  written with other arguments (anything but paths and intervals) is refused. Every
  ``snapshot_every`` steps the weights the bundle would export (the EMA) are written as a
  bundle of their own under snapshots/step_N/, for seam_export.train_curve.
- A fraction ``holdout`` of each task's successful episodes (the last ones by file order) is
  held out; every ``eval_every`` steps the loss on a fixed held-out batch (fixed t and ε) is
  logged, so the curve is comparable across logs.
- Outputs in ``out``: the bundle (export.write_bundle: manifest.json with the demos'
  quantile stats, prefix.pt, expert.pt), ``train_log.jsonl`` (one JSON object per log
  line: stage ("prefix" or "flow"), step, loss, lr, grad_norm, wall and CPU seconds per
  step, elapsed, ETA of the whole run, and the held-out loss where measured) and ``train_config.json`` (the command, every argument, the model config,
  parameter counts, the demos' checksum and generator block, the statistics with any
  coincident-quantile fallbacks, thread settings, versions, wall times).
- Progress lines go to stdout, prefixed "[train]". Exit status 0 on success, 2 on bad
  arguments, 1 on bad demos (the message names the field).
"""

import os

if __name__ == "__main__":
    from .cli_env import prepare_process

    prepare_process()

import argparse  # noqa: E402
import contextlib  # noqa: E402
import copy  # noqa: E402
import ctypes  # noqa: E402
import ctypes.util  # noqa: E402
import dataclasses  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import shlex  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

from .attention import MASK_VALUE  # noqa: E402
from .chunk_mlp import ChunkMLPPolicy, init_chunk_mlp  # noqa: E402
from .config import CONFIGS, ModelConfig, count_params, get_config  # noqa: E402
from .demos import (STATE_BOUNDS, ChunkSampler, DemoEpisode, DemoSet, TrainBatch, load_demos,  # noqa: E402
                    norm_stats)
from .expert import ExpertModule  # noqa: E402
from .export import write_bundle  # noqa: E402
from .pi05 import INIT_STD, Pi05Policy, init_weights  # noqa: E402
from .prefix import PrefixModule  # noqa: E402
from .prompt import (FIRST_STATE_TOKEN_ID, NUM_STATE_BINS, PromptEncoder, discretize_state,  # noqa: E402
                     longest_prompt_tokens, state_bin_centres)
from .sim_lib import SimLibrary, TopViewCamera, default_lib_path  # noqa: E402

LOG_NAME = "train_log.jsonl"
CONFIG_NAME = "train_config.json"
CHECKPOINT_NAME = "checkpoint.pt"
SNAPSHOT_DIR = "snapshots"
AUTOCASTS = ("none", "bf16")
T_MIN = 0.001  # openpi: t = beta(1.5, 1) * 0.999 + 0.001, never exactly 0


@dataclasses.dataclass
class TrainArgs:
    demos: str
    out: str
    config: str = "bifurcation"
    seed: int = 0
    steps: int = 1000
    batch: int = 32
    draws: int = 4
    lr: float = 1e-3
    warmup: int = 100
    min_lr_ratio: float = 0.05
    weight_decay: float = 1e-4
    grad_clip: float = 1.0
    threads: int = 1
    log_every: int = 25
    eval_every: int = 100
    eval_batch: int = 64
    holdout: float = 0.05
    prefix_steps: int = 0
    prefix_batch: int = 64
    prefix_lr: float = 1e-3
    prefix_warmup: int = 20
    readout_weight: float = 0.0
    ema_decay: float = 0.0
    camera: str = "top-view"
    sim_lib: Optional[str] = None
    state_bounds: str = "demos"
    autocast: str = "none"
    checkpoint_dir: Optional[str] = None
    checkpoint_every: int = 0
    snapshot_every: int = 0
    resume: bool = False
    # A warm restart: resume a finished run of `extend_from` steps and go on to `steps`, the
    # learning rate following the cosine schedule of a `steps`-long run from there on.
    extend_from: int = 0
    # Stop after this many flow steps in this invocation (0 = run to the end): the run is
    # checkpointed and left unfinished, to be resumed later (time-sliced training).
    stop_after: int = 0


# glibc mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_TOP_PAD = -2
_M_MMAP_THRESHOLD = -3


def keep_freed_memory() -> bool:
    """Keep freed tensor memory in the heap instead of returning it to the kernel.

    Backward allocates and frees many buffers of a few MB to ~20 MB per step (attention
    probabilities and their slice gradients). By default glibc serves those with fresh
    mmap pages or trims them off the heap, so every step page-faults its working set
    back in; on the shared 2-core machine that made a step ~3x slower than with the
    memory kept (measured: 6.0 s vs 2.0 s per step under load). Numerics are unaffected.
    Returns False where glibc's mallopt is unavailable.
    """
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    ok = mallopt(_M_MMAP_THRESHOLD, 32 << 20)  # the largest threshold glibc accepts
    ok &= mallopt(_M_TRIM_THRESHOLD, 1 << 30)
    ok &= mallopt(_M_TOP_PAD, 256 << 20)
    return bool(ok)


def sample_time(n: int, generator: torch.Generator) -> torch.Tensor:
    """t ~ 0.001 + 0.999·Beta(1.5, 1), drawn as u^(2/3) (the inverse of the CDF t^1.5)."""
    u = torch.rand(n, generator=generator)
    return T_MIN + (1.0 - T_MIN) * u.pow(2.0 / 3.0)


def learning_rate(step: int, steps: int, warmup: int, peak: float, min_ratio: float) -> float:
    """Linear warm-up over ``warmup`` steps, then cosine decay to min_ratio·peak at ``steps``."""
    if warmup > 0 and step < warmup:
        return peak * (step + 1) / warmup
    span = max(1, steps - warmup)
    progress = min(1.0, (step - warmup) / span)
    floor = peak * min_ratio
    return floor + (peak - floor) * 0.5 * (1.0 + math.cos(math.pi * progress))


def split_episodes(demos: DemoSet, holdout: float) -> Tuple[List[DemoEpisode], List[DemoEpisode]]:
    """(train, held out): the last ceil(holdout·n) successful episodes of each task are held out."""
    train: List[DemoEpisode] = []
    held: List[DemoEpisode] = []
    by_task: Dict[int, List[DemoEpisode]] = {}
    for e in demos.training_episodes():
        by_task.setdefault(e.task, []).append(e)
    for task in sorted(by_task):
        eps = by_task[task]
        n_held = min(len(eps) - 1, math.ceil(holdout * len(eps))) if holdout > 0 else 0
        train += eps[: len(eps) - n_held]
        held += eps[len(eps) - n_held :]
    return train, held


@torch.no_grad()
def init_state_token_embeddings(policy: Pi05Policy, seed: int) -> None:
    """Give the 256 state-bin tokens an order before training starts.

    A freshly drawn embedding row per bin carries no notion that bin 130 lies between 129
    and 131; the LM would have to learn the order from the few samples that land in each
    bin. Instead row b is a random Fourier feature of its bin centre v_b = −1 + (b + ½)/128:
    sin and cos of f_k·v_b + φ_k, frequencies log-uniform in [0.5, 64] rad per normalized
    unit (the highest turns half a radian per bin, so neighbours stay apart), scaled to the
    table's INIT_STD. Only the initial values change; the table is trained and exported as
    any other embedding."""
    table = policy.paligemma_with_expert.paligemma.model.language_model.embed_tokens.weight
    half = table.shape[1] // 2
    gen = torch.Generator().manual_seed(seed * 1_000_003 + 97)
    freqs = torch.exp(torch.empty(half).uniform_(math.log(0.5), math.log(64.0), generator=gen))
    phases = torch.rand(half, generator=gen) * (2.0 * math.pi)
    centres = torch.from_numpy(state_bin_centres(np.arange(NUM_STATE_BINS)))
    angles = centres[:, None] * freqs[None, :] + phases[None, :]
    features = torch.cat([angles.sin(), angles.cos()], dim=1) * (INIT_STD * math.sqrt(2.0))
    table[FIRST_STATE_TOKEN_ID:FIRST_STATE_TOKEN_ID + NUM_STATE_BINS, : 2 * half] = features


class FlowMatchingTrainer:
    """Holds the policy, its two modules and the batch builder; one ``loss`` per batch."""

    def __init__(self, cfg: ModelConfig, seed: int):
        self.cfg = cfg
        if cfg.architecture == "chunk_mlp":
            # π0.5's contract around an MLP (chunk_mlp.py): the same two programs, trained alike.
            self.policy = init_chunk_mlp(ChunkMLPPolicy(cfg), seed)
            self.policy.train()
            self.prefix = self.policy.prefix_module
            self.expert = self.policy.expert_module
            self.encoder = PromptEncoder(cfg.max_tokens, cfg.state_input)
            return
        self.policy = init_weights(Pi05Policy(cfg), seed)
        if cfg.state_input == "state_tokens":
            init_state_token_embeddings(self.policy, seed)
        self.policy.train()
        self.prefix = PrefixModule(self.policy)
        self.expert = ExpertModule(self.policy)
        self.encoder = PromptEncoder(cfg.max_tokens, cfg.state_input)

    def observation(self, prompts: Sequence[str], normalized_states: np.ndarray,
                    images: Optional[np.ndarray] = None):
        """The prefix inputs the server would build for these observations: ``images`` are
        uint8 [B, S, S, 3] pictures for the first camera (at the model's size, so copied, not
        resampled), or None for a masked camera."""
        b, cfg = len(prompts), self.cfg
        tokens = np.zeros((b, cfg.max_tokens), dtype=np.int64)
        mask = np.zeros((b, cfg.max_tokens), dtype=bool)
        for i, (prompt, state) in enumerate(zip(prompts, normalized_states)):
            tokens[i], mask[i], _ = self.encoder.encode(prompt, state)
        s = cfg.vision.image_size
        pixels = torch.full((b, cfg.num_cameras, 3, s, s), -1.0)
        image_mask = torch.zeros(b, cfg.num_cameras, dtype=torch.bool)
        if images is not None:
            pixels[:, :1] = TopViewCamera.model_pixels(images)
            image_mask[:, 0] = True
        return pixels, image_mask, torch.from_numpy(tokens), torch.from_numpy(mask)

    def prefix_cache(self, prompts: Sequence[str], normalized_states: np.ndarray,
                     images: Optional[np.ndarray] = None):
        """(K, V, prefix_mask) of the prefix for these observations, with gradients."""
        return self.prefix(*self.observation(prompts, normalized_states, images))

    def flow_loss(self, K: torch.Tensor, V: torch.Tensor, prefix_mask: torch.Tensor, chunks: np.ndarray, draws: int,
                  generator: torch.Generator) -> torch.Tensor:
        """The flow-matching loss of ``draws`` (t, ε) pairs per observation on a prefix cache."""
        if draws > 1:
            K = K.repeat_interleave(draws, dim=1)
            V = V.repeat_interleave(draws, dim=1)
            prefix_mask = prefix_mask.repeat_interleave(draws, dim=0)
        x0 = torch.from_numpy(chunks).repeat_interleave(draws, dim=0)
        n = x0.shape[0]
        eps = torch.randn(x0.shape, generator=generator)
        t = sample_time(n, generator)
        tb = t[:, None, None]
        x_t = (1.0 - tb) * x0 + tb * eps
        v = self.expert(x_t, t, K, V, prefix_mask)
        r = self.cfg.real_action_dim
        return (v[:, :, :r] - (eps - x0)[:, :, :r]).square().mean()

    def loss(self, prompts: Sequence[str], normalized_states: np.ndarray, chunks: np.ndarray, draws: int,
             generator: torch.Generator, images: Optional[np.ndarray] = None) -> torch.Tensor:
        return self.flow_loss(*self.prefix_cache(prompts, normalized_states, images), chunks, draws, generator)


class WeightAverage:
    """An exponential moving average of the policy's parameters, exported instead of the last
    iterate when enabled (as diffusion policies commonly do: it averages out the step-to-step
    noise of the flow-matching gradients). The decay ramps up as min(decay, (1 + n) / (10 + n))
    so the first updates do not freeze the random init into the average."""

    def __init__(self, params: List[torch.nn.Parameter], decay: float):
        self.params = params
        self.decay = decay
        self.updates = 0
        self.shadow = [p.detach().clone() for p in params]

    @torch.no_grad()
    def update(self) -> None:
        d = min(self.decay, (1.0 + self.updates) / (10.0 + self.updates))
        self.updates += 1
        for avg, p in zip(self.shadow, self.params):
            avg.mul_(d).add_(p.detach(), alpha=1.0 - d)

    @torch.no_grad()
    def swap(self) -> None:
        """Exchange the live parameters and the average (call twice to restore)."""
        for avg, p in zip(self.shadow, self.params):
            tmp = p.detach().clone()
            p.copy_(avg)
            avg.copy_(tmp)


def _sha256(path: str) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()


def _thread_settings() -> Dict[str, Any]:
    return {
        "torch_num_threads": torch.get_num_threads(),
        "torch_interop_threads": torch.get_num_interop_threads(),
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
    }


class PromptReadout(nn.Module):
    """Training-only probe of the prefix pre-training stage; never exported.

    Per LM layer, ``num_queries`` learned queries attend over that layer's K/V cache (valid
    prefix tokens only), the way the expert's action tokens read the prefix; a linear map
    of all attention outputs predicts the state the prompt spells out.
    """

    def __init__(self, cfg: ModelConfig, seed: int, num_queries: int = 4):
        super().__init__()
        g = torch.Generator().manual_seed(seed)
        hd = cfg.head_dim
        self.scale = hd**-0.5
        self.query = nn.Parameter(torch.randn(cfg.num_layers, num_queries, hd, generator=g) * self.scale)
        self.out = nn.Linear(cfg.num_layers * num_queries * hd, cfg.state_dim)
        with torch.no_grad():
            self.out.weight.normal_(0.0, 0.02, generator=g)
            self.out.bias.zero_()

    def forward(self, K: torch.Tensor, V: torch.Tensor, prefix_mask: torch.Tensor) -> torch.Tensor:
        scores = torch.einsum("lqd,lbpd->lbqp", self.query, K) * self.scale
        scores = scores.masked_fill(torch.logical_not(prefix_mask)[None, :, None, :], MASK_VALUE)
        read = torch.einsum("lbqp,lbpd->blqd", scores.softmax(dim=-1), V)
        return self.out(read.reshape(read.shape[0], -1))


def prompt_state_targets(normalized_states: np.ndarray) -> torch.Tensor:
    """What the prompt says about the state: the centre of each value's bin, in [−1, 1]."""
    return torch.from_numpy(state_bin_centres([discretize_state(s) for s in normalized_states]))


class _StageLog:
    """Progress lines and train_log.jsonl records, with the ETA of the whole run."""

    def __init__(self, path: str, total_steps: int, log: Callable[[str], None],
                 resumed: Optional[Dict[str, Any]] = None):
        """``resumed`` (a checkpoint's "log" entry) continues an interrupted run's log: its
        records are rewritten first, and elapsed time counts on from where it stopped."""
        self.file = open(path, "w")
        self.total_steps = total_steps
        self.log = log
        self.records: List[Dict[str, Any]] = []
        self.steps_done = 0
        elapsed = 0.0
        if resumed is not None:
            self.records = list(resumed["records"])
            self.steps_done = int(resumed["steps_done"])
            elapsed = float(resumed["elapsed_s"])
            for entry in self.records:
                self.file.write(json.dumps(entry) + "\n")
            self.file.flush()
        self.start = time.perf_counter() - elapsed

    def state(self) -> Dict[str, Any]:
        return {"records": list(self.records), "steps_done": self.steps_done,
                "elapsed_s": time.perf_counter() - self.start}

    def stage(self, name: str, steps: int, log_every: int, eval_every: int,
              held_out: Optional[Callable[[], Dict[str, Any]]] = None, first_step: int = 0):
        losses: List[float] = []
        window_start = time.perf_counter()
        window_cpu = time.process_time()
        stage_start = window_start
        last_logged = first_step

        def record(step: int, loss: float, lr: float, grad_norm: float, **extra: float) -> None:
            nonlocal window_start, window_cpu, last_logged
            losses.append(loss)
            self.steps_done += 1
            done = step + 1
            if not (done % log_every == 0 or done == steps or done == 1):
                return
            now = time.perf_counter()
            n_window = done - last_logged
            last_logged = done
            sec_per_step = (now - window_start) / n_window
            cpu_per_step = (time.process_time() - window_cpu) / n_window
            window_start, window_cpu = now, time.process_time()
            # At this stage's average rate (a later, costlier stage makes it an underestimate).
            remaining = self.total_steps - self.steps_done
            eta = (now - stage_start) / max(1, done - first_step) * remaining
            entry: Dict[str, Any] = {
                "stage": name,
                "step": done,
                "loss": float(np.mean(losses[-n_window:])),
                "lr": lr,
                "grad_norm": grad_norm,
                **extra,
                "sec_per_step": sec_per_step,
                # CPU seconds of this process per step: on a machine shared with other jobs the
                # wall time stretches, this much less so.
                "cpu_sec_per_step": cpu_per_step,
                "elapsed_s": now - self.start,
                "eta_s": eta,
            }
            if held_out is not None and (done % eval_every == 0 or done == steps):
                entry.update(held_out())
            self.records.append(entry)
            self.file.write(json.dumps(entry) + "\n")
            self.file.flush()
            held = entry.get("held_out_loss")
            held_text = f" held-out {held:.4f}" if held is not None else ""
            for key, value in extra.items():
                held_text += f" {key} {value:.4f}"
            if "held_out_rmse_bins" in entry:
                held_text += " (rmse bins " + " ".join(f"{b:.1f}" for b in entry["held_out_rmse_bins"]) + ")"
            self.log(f"[train] {name} {done}/{steps} loss {entry['loss']:.4f}{held_text} lr {lr:.2e} "
                     f"|g| {grad_norm:.2f} {sec_per_step:.3f}s/step (cpu {cpu_per_step:.3f}s) elapsed {entry['elapsed_s'] / 60:.1f}m "
                     f"ETA {eta / 60:.1f}m")

        return record

    def close(self) -> None:
        self.file.close()


def _resume_key(args: TrainArgs) -> Dict[str, Any]:
    """The arguments a checkpoint must agree with to be resumed (all but where files go and how
    often they are written)."""
    skip = {"out", "resume", "checkpoint_dir", "checkpoint_every", "snapshot_every", "log_every", "stop_after"}
    if args.extend_from == 0:
        skip.add("extend_from")  # so checkpoints written before the option existed still resume
    return {k: v for k, v in dataclasses.asdict(args).items() if k not in skip}


def _extends(saved: Dict[str, Any], saved_step: int, args: TrainArgs) -> bool:
    """True when ``saved`` is the finished ``extend_from``-step run this one extends."""
    if args.extend_from <= 0 or saved.get("steps") != args.extend_from or saved_step != args.extend_from:
        return False
    return {**saved, "steps": args.steps, "extend_from": args.extend_from} == _resume_key(args)


def _optimizer(params: List[torch.nn.Parameter], lr: float, weight_decay: float) -> torch.optim.Optimizer:
    decay = [p for p in params if p.dim() >= 2]
    no_decay = [p for p in params if p.dim() < 2]
    groups = [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
    return torch.optim.AdamW(groups, lr=lr, betas=(0.9, 0.95))


def _step(optimizer: torch.optim.Optimizer, loss: torch.Tensor, params: List[torch.nn.Parameter], lr: float,
          grad_clip: float) -> float:
    for group in optimizer.param_groups:
        group["lr"] = lr
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    grad_norm = float(torch.nn.utils.clip_grad_norm_(params, grad_clip))
    optimizer.step()
    return grad_norm


CAMERAS = ("top-view", "none")


def _camera(args: TrainArgs, cfg: ModelConfig) -> Optional[TopViewCamera]:
    """The first camera's source: the simulator's top view, or None (masked)."""
    if args.camera not in CAMERAS:
        raise ValueError(f"camera must be one of {CAMERAS}, got {args.camera!r}")
    if args.camera == "none":
        return None
    path = args.sim_lib or default_lib_path()
    if not path or not os.path.isfile(path):
        raise ValueError("camera top-view needs libseam_sim_c.so: pass --sim-lib or set SEAM_SIM_C_LIB "
                         f"(looked for {path!r})")
    return TopViewCamera(SimLibrary(path), cfg.vision.image_size)


def train(args: TrainArgs, log: Optional[Callable[[str], None]] = None,
          argv: Optional[Sequence[str]] = None) -> Dict[str, Any]:
    """Run the whole training + export; returns the summary written into train_config.json."""
    log = log or (lambda msg: print(msg, flush=True))
    t_start = time.perf_counter()
    if args.steps < 1 or args.batch < 1 or args.draws < 1 or args.prefix_steps < 0 or args.prefix_batch < 1:
        raise ValueError("steps, batch, draws and prefix_batch must be >= 1, prefix_steps >= 0")
    if args.autocast not in AUTOCASTS:
        raise ValueError(f"autocast must be one of {AUTOCASTS}, got {args.autocast!r}")
    if args.state_bounds not in STATE_BOUNDS:
        raise ValueError(f"state_bounds must be one of {STATE_BOUNDS}, got {args.state_bounds!r}")
    if (args.checkpoint_every > 0 or args.snapshot_every > 0 or args.resume) and not args.checkpoint_dir:
        raise ValueError("checkpoint_every, snapshot_every and resume need checkpoint_dir")
    if args.stop_after and not args.checkpoint_dir:
        raise ValueError("stop_after needs checkpoint_dir")
    if args.extend_from and (not args.resume or args.extend_from >= args.steps):
        raise ValueError("extend_from needs resume and must be below steps")
    if args.resume and args.prefix_steps > 0:
        raise ValueError("resume continues the flow stage only: it needs prefix_steps 0")
    cfg = get_config(args.config)
    torch.set_num_threads(args.threads)
    malloc_tuned = keep_freed_memory()

    demos = load_demos(args.demos)
    if demos.state_dim != cfg.state_dim or demos.action_dim != cfg.real_action_dim:
        raise ValueError(
            f"demos have state_dim {demos.state_dim} / action dims {demos.action_dim}, config {cfg.name} expects "
            f"{cfg.state_dim} / {cfg.real_action_dim}"
        )
    # The task labels, in the suite's order: the bundle lists them as its example prompts.
    task_prompts = [t.prompt for t in demos.tasks]
    longest = longest_prompt_tokens(task_prompts, cfg.state_dim, cfg.state_input)
    if longest > cfg.max_tokens:
        raise ValueError(f"the longest task prompt needs {longest} tokens > max_tokens {cfg.max_tokens}")
    stats = norm_stats(demos, args.state_bounds)
    train_eps, held_eps = split_episodes(demos, args.holdout)
    sampler = ChunkSampler(demos, stats, cfg.horizon, cfg.action_dim, episodes=train_eps)
    held_sampler = ChunkSampler(demos, stats, cfg.horizon, cfg.action_dim, episodes=held_eps) if held_eps else None
    n_failed = len(demos.episodes) - len(demos.training_episodes())
    log(f"[train] demos {args.demos}: {len(demos.tasks)} tasks, {len(demos.episodes)} episodes "
        f"({n_failed} not successful, skipped), {len(train_eps)} train / {len(held_eps)} held out, "
        f"{sampler.num_samples} training steps; longest prompt {longest}/{cfg.max_tokens} tokens")
    for key, notes in stats.fallbacks.items():
        log(f"[train] {key} stats fallback: {'; '.join(notes)}")

    trainer = FlowMatchingTrainer(cfg, args.seed)
    camera = _camera(args, cfg)
    if camera is not None:
        log(f"[train] camera: the simulator's top view at {cfg.vision.image_size} px ({camera.sim.path})")

    def views(batch: TrainBatch) -> Optional[np.ndarray]:
        return camera.render(batch.tasks, batch.raw_states) if camera is not None else None
    counts = count_params(cfg)
    log(f"[train] {cfg.name}: prefix {counts['prefix']:,} + expert {counts['expert']:,} parameters; "
        f"threads {_thread_settings()}")
    seeds = [args.seed * 1_000_003 + k for k in range(1, 8)]
    batch_gen = torch.Generator().manual_seed(seeds[0])
    noise_gen = torch.Generator().manual_seed(seeds[1])
    held_batch = held_sampler.sample_batch(args.eval_batch, torch.Generator().manual_seed(seeds[2])) if held_sampler else None
    held_images = views(held_batch) if held_batch is not None else None

    os.makedirs(args.out, exist_ok=True)
    checkpoint_path = os.path.join(args.checkpoint_dir, CHECKPOINT_NAME) if args.checkpoint_dir else None
    resumed: Optional[Dict[str, Any]] = None
    if args.resume and checkpoint_path and os.path.isfile(checkpoint_path):
        resumed = torch.load(checkpoint_path)
        if resumed["args"] != _resume_key(args) and not _extends(resumed["args"], int(resumed["step"]), args):
            raise ValueError(f"checkpoint {checkpoint_path} was written by a run with other arguments: "
                             f"{resumed['args']} (this run: {_resume_key(args)})")
        log(f"[train] resuming from {checkpoint_path} at flow step {resumed['step']}/{args.steps}")
    elif args.resume:
        log(f"[train] --resume: no checkpoint at {checkpoint_path}, starting from step 0")
    progress = _StageLog(os.path.join(args.out, LOG_NAME), args.prefix_steps + args.steps, log,
                         resumed["log"] if resumed else None)
    stage_seconds: Dict[str, float] = dict(resumed["stage_seconds"]) if resumed else {}
    resumed_flow_seconds = float(sum(stage_seconds.values()))
    autocast = args.autocast == "bf16"

    def compute_precision():
        # bf16 autocast for the training passes only: oneDNN runs bf16 matmuls several times
        # faster than fp32 on this CPU; the master weights, the optimizer and the exported
        # bundle stay float32, and held-out losses are measured in float32.
        if not autocast:
            return contextlib.nullcontext()
        return torch.autocast("cpu", dtype=torch.bfloat16)
    readout: Optional[PromptReadout] = None
    readout_after: Dict[str, Any] = {}
    if args.prefix_steps > 0 or args.readout_weight > 0:
        readout = PromptReadout(cfg, seeds[3])

    def readout_error(K: torch.Tensor, V: torch.Tensor, mask: torch.Tensor, states: np.ndarray) -> torch.Tensor:
        assert readout is not None
        return readout(K, V, mask) - prompt_state_targets(states)

    def held_readout() -> Dict[str, Any]:
        if held_batch is None or readout is None:
            return {}
        with torch.no_grad():
            err = readout_error(*trainer.prefix_cache(held_batch.prompts, held_batch.states, held_images),
                                held_batch.states)
        # Per state dim, in bins (1/128 of normalized units): how exactly the prefix reads.
        return {"held_out_readout_loss": float(err.square().mean()),
                "held_out_rmse_bins": (err.square().mean(dim=0).sqrt() * 128.0).tolist()}

    stopped_at: Optional[int] = None
    try:
        if args.prefix_steps > 0:
            # Stage 1, prefix pre-training (see the contract).
            assert readout is not None
            t0 = time.perf_counter()
            params = list(trainer.prefix.parameters()) + list(readout.parameters())
            optimizer = _optimizer(params, args.prefix_lr, args.weight_decay)

            def held_prefix() -> Dict[str, Any]:
                out = held_readout()
                return {"held_out_loss": out.pop("held_out_readout_loss"), **out} if out else {}

            record = progress.stage("prefix", args.prefix_steps, args.log_every, args.eval_every, held_prefix)
            for step in range(args.prefix_steps):
                lr = learning_rate(step, args.prefix_steps, args.prefix_warmup, args.prefix_lr, args.min_lr_ratio)
                batch = sampler.sample_batch(args.prefix_batch, batch_gen)
                cache = trainer.prefix_cache(batch.prompts, batch.states, views(batch))
                loss = readout_error(*cache, batch.states).square().mean()
                record(step, float(loss), lr, _step(optimizer, loss, params, lr, args.grad_clip))
            stage_seconds["prefix"] = time.perf_counter() - t0

        # Stage 2, flow matching: the policy as the bundle will run it, prefix and expert;
        # with readout_weight > 0 the readout's loss on the same prefix pass is added.
        t0 = time.perf_counter()
        cotrain = args.readout_weight > 0
        params = list(trainer.policy.parameters())
        if cotrain:
            assert readout is not None
            params += list(readout.parameters())
        optimizer = _optimizer(params, args.lr, args.weight_decay)
        average = WeightAverage(list(trainer.policy.parameters()), args.ema_decay) if args.ema_decay > 0 else None
        first_step = 0
        if resumed is not None:
            with torch.no_grad():
                for p, saved in zip(params, resumed["params"]):
                    p.copy_(saved)
                if average is not None:
                    for avg, saved in zip(average.shadow, resumed["ema"]):
                        avg.copy_(saved)
                    average.updates = int(resumed["ema_updates"])
            optimizer.load_state_dict(resumed["optimizer"])
            batch_gen.set_state(resumed["batch_gen"])
            noise_gen.set_state(resumed["noise_gen"])
            first_step = int(resumed["step"])
            t0 -= float(stage_seconds.get("flow", 0.0))

        def save_checkpoint(done: int) -> None:
            # Everything the next steps depend on, so a resumed run reproduces the weights of an
            # uninterrupted one bit for bit (same threads and torch build). Written atomically.
            assert checkpoint_path is not None
            state = {
                "args": _resume_key(args), "step": done, "params": [p.detach().clone() for p in params],
                "ema": [a.clone() for a in average.shadow] if average is not None else [],
                "ema_updates": average.updates if average is not None else 0,
                "optimizer": optimizer.state_dict(), "batch_gen": batch_gen.get_state(),
                "noise_gen": noise_gen.get_state(), "log": progress.state(),
                "stage_seconds": dict(stage_seconds, flow=time.perf_counter() - t0),
            }
            os.makedirs(args.checkpoint_dir, exist_ok=True)
            torch.save(state, checkpoint_path + ".tmp")
            os.replace(checkpoint_path + ".tmp", checkpoint_path)

        def save_snapshot(done: int) -> None:
            # The weights the bundle would export now (the average, if any), as a bundle of its
            # own for the steps-against-success curve (seam_export.train_curve).
            assert args.checkpoint_dir is not None
            snap = copy.deepcopy(trainer.policy)
            if average is not None:
                with torch.no_grad():
                    for p, avg in zip(snap.parameters(), average.shadow):
                        p.copy_(avg)
            snap_dir = os.path.join(args.checkpoint_dir, SNAPSHOT_DIR, f"step_{done:06d}")
            write_bundle(snap, args.seed, snap_dir, name=cfg.display_name, normalization=stats.manifest_entry(),
                         log=lambda _msg: None, example_prompts=task_prompts)
            # The evaluators read how the bundle sees (args.camera) from its training record.
            with open(os.path.join(snap_dir, CONFIG_NAME), "w") as f:
                json.dump({"args": dataclasses.asdict(args), "snapshot_step": done}, f, indent=2)
                f.write("\n")

        def held_flow_loss() -> float:
            with torch.no_grad():  # the same t and ε every time, so the curve is comparable
                gen = torch.Generator().manual_seed(seeds[4])
                return float(trainer.loss(held_batch.prompts, held_batch.states, held_batch.chunks, draws=4,
                                          generator=gen, images=held_images))

        def held_flow() -> Dict[str, Any]:
            if held_batch is None:
                return {}
            out: Dict[str, Any] = {"held_out_loss": held_flow_loss()}
            if average is not None:
                average.swap()
                out["held_out_loss_ema"] = held_flow_loss()
                average.swap()
            if cotrain:
                out.update(held_readout())
            return out

        record = progress.stage("flow", args.steps, args.log_every, args.eval_every, held_flow, first_step)
        for step in range(first_step, args.steps):
            lr = learning_rate(step, args.steps, args.warmup, args.lr, args.min_lr_ratio)
            batch = sampler.sample_batch(args.batch, batch_gen)
            with compute_precision():
                K, V, mask = trainer.prefix_cache(batch.prompts, batch.states, views(batch))
                loss = trainer.flow_loss(K, V, mask, batch.chunks, args.draws, noise_gen)
                extra: Dict[str, float] = {}
                total = loss
                if cotrain:
                    readout_loss = readout_error(K, V, mask, batch.states).square().mean()
                    total = loss + args.readout_weight * readout_loss
                    extra["readout_loss"] = float(readout_loss)
            grad_norm = _step(optimizer, total, params, lr, args.grad_clip)
            if average is not None:
                average.update()
            record(step, float(loss), lr, grad_norm, **extra)
            done = step + 1
            if args.snapshot_every > 0 and done % args.snapshot_every == 0:
                save_snapshot(done)
            # The last step is checkpointed too, so a finished run can be extended (extend_from).
            if args.checkpoint_every > 0 and (done % args.checkpoint_every == 0 or done == args.steps):
                save_checkpoint(done)
            if args.stop_after > 0 and done - first_step >= args.stop_after and done < args.steps:
                save_checkpoint(done)
                stopped_at = done
                break
        stage_seconds["flow"] = time.perf_counter() - t0
        if average is not None:
            average.swap()  # the policy now holds the averaged weights, which are exported
        if args.prefix_steps > 0 and not cotrain:
            # The frozen stage-1 probe on the final prefix: how much flow matching moved the
            # features the probe reads (a diagnostic only).
            readout_after = held_readout()
    finally:
        progress.close()
    if stopped_at is not None:
        log(f"[train] stopped after flow step {stopped_at}/{args.steps} (stop_after {args.stop_after}); "
            "resume to continue")
        return {"stopped_at": stopped_at}
    records = progress.records
    flow_records = [r for r in records if r["stage"] == "flow"]
    train_seconds = sum(stage_seconds.values())

    t_export = time.perf_counter()
    manifest = write_bundle(trainer.policy, args.seed, args.out, name=cfg.display_name,
                            normalization=stats.manifest_entry(), log=log, example_prompts=task_prompts)
    export_seconds = time.perf_counter() - t_export
    summary: Dict[str, Any] = {
        "command": "/usr/bin/python3 -m seam_export.train " + " ".join(shlex.quote(a) for a in (argv or [])),
        "args": dataclasses.asdict(args),
        "model_config": dataclasses.asdict(cfg),
        "param_count": {"prefix": counts["prefix"], "expert": counts["expert"], "total": counts["total"]},
        "demos": {
            "path": args.demos,
            "sha256": _sha256(args.demos),
            "generator": demos.generator,
            "tasks": [dataclasses.asdict(t) for t in demos.tasks],
            "episodes": len(demos.episodes),
            "train_episodes": len(train_eps),
            "held_out_episodes": len(held_eps),
            "train_samples": sampler.num_samples,
        },
        "longest_prompt_tokens": longest,
        "normalization": stats.manifest_entry(),
        "normalization_fallbacks": stats.fallbacks,
        "objective": {
            "x_t": "(1 - t) * x0 + t * eps",
            "target": "eps - x0",
            "t": "0.001 + 0.999 * Beta(1.5, 1)",
            "loss": "MSE over the real action dims",
            "chunk_padding": "zero deltas after the episode's end (robot units), then normalized",
            "prefix_pretraining": (
                f"{args.prefix_steps} steps: per-layer query readout of the prefix K/V regresses the prompt's "
                "state bins (centres, in [-1, 1]); the readout is discarded" if args.prefix_steps else None),
            "prefix_readout_cotraining": (
                f"flow loss + {args.readout_weight} x the readout's MSE on the same prefix pass; the readout is "
                "discarded" if args.readout_weight > 0 else None),
        },
        "threads": _thread_settings(),
        "malloc_keeps_freed_memory": malloc_tuned,
        "versions": {"torch": torch.__version__, "numpy": np.__version__, "python": platform.python_version()},
        "final_loss": flow_records[-1]["loss"],
        "final_held_out_loss": flow_records[-1].get("held_out_loss"),
        "final_held_out_loss_ema": flow_records[-1].get("held_out_loss_ema"),
        "exported_weights": "ema" if args.ema_decay > 0 else "last",
        "prefix_probe_after_flow": readout_after,
        "stage_seconds": stage_seconds,
        "train_seconds": train_seconds,
        "export_seconds": export_seconds,
        # This invocation's wall clock plus the flow time of the pieces it resumed, so a
        # resumed or extended run reports its whole cost.
        "total_seconds": time.perf_counter() - t_start + resumed_flow_seconds,
        "bundle_files": manifest["files"],
    }
    with open(os.path.join(args.out, CONFIG_NAME), "w") as f:
        json.dump(summary, f, indent=2)
        f.write("\n")
    log(f"[train] done: {args.prefix_steps} + {args.steps} steps in {train_seconds / 60:.1f} min "
        f"(+ export {export_seconds:.1f}s), final flow loss {summary['final_loss']:.4f}")
    return summary


def _parse(argv: Optional[Sequence[str]]) -> TrainArgs:
    defaults = TrainArgs(demos="", out="")
    parser = argparse.ArgumentParser(prog="python -m seam_export.train", description=__doc__.splitlines()[0])
    parser.add_argument("--demos", required=True, help="seam-demos/1 JSON file")
    parser.add_argument("--out", required=True, help="bundle directory (created if missing)")
    parser.add_argument("--config", default=defaults.config, choices=sorted(CONFIGS))
    parser.add_argument("--camera", default=defaults.camera, choices=CAMERAS,
                        help="the first camera: the simulator's top view (default), or masked")
    parser.add_argument("--sim-lib", default=None, help="libseam_sim_c.so for the top view (default: "
                        "$SEAM_SIM_C_LIB, then $SEAM_BUILD_DIR/tools/sim/libseam_sim_c.so)")
    parser.add_argument("--state-bounds", default=defaults.state_bounds, choices=STATE_BOUNDS,
                        help="state normalization bounds: the demos' q01/q99 (default) or the simulator's workspace")
    parser.add_argument("--autocast", default=defaults.autocast, choices=AUTOCASTS,
                        help="compute dtype of the training passes (bf16: torch.autocast; weights stay float32)")
    parser.add_argument("--checkpoint-dir", default=None,
                        help="where checkpoint.pt and snapshots/step_N/ go (needed by the next three)")
    parser.add_argument("--checkpoint-every", type=int, default=0, help="flow steps between checkpoints; 0: none")
    parser.add_argument("--snapshot-every", type=int, default=0,
                        help="flow steps between exported snapshot bundles (for train_curve); 0: none")
    parser.add_argument("--resume", action="store_true",
                        help="continue from checkpoint-dir/checkpoint.pt if it exists (same arguments)")
    for name in ("seed", "steps", "batch", "draws", "warmup", "threads", "log_every", "eval_every", "eval_batch",
                 "prefix_steps", "prefix_batch", "prefix_warmup", "extend_from", "stop_after"):
        parser.add_argument("--" + name.replace("_", "-"), type=int, default=getattr(defaults, name))
    for name in ("lr", "min_lr_ratio", "weight_decay", "grad_clip", "holdout", "prefix_lr", "readout_weight",
                 "ema_decay"):
        parser.add_argument("--" + name.replace("_", "-"), type=float, default=getattr(defaults, name))
    return TrainArgs(**vars(parser.parse_args(argv)))


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parse(argv)
    try:
        train(args, argv=argv)
    except ValueError as err:
        print(f"[train] error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
