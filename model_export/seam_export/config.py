"""Model configurations, the registry, and analytic parameter / FLOP counts.

Contract
- ``CONFIGS`` maps exactly ``tiny``, ``pi05-small``, ``pi05``, ``bifurcation``,
  ``bifurcation-mlp`` (the bifurcation policy as π0.5's contract around an MLP, chunk_mlp.py)
  and ``bifurcation-label-mlp`` (the same with the task keyed on the whole label) to a frozen
  ``ModelConfig``. ``tiny`` (< 1M params) is for tests, ``pi05-small`` (about 1/20 of the real
  compute) for CPU benchmarking, ``pi05`` has the real pi0.5 sizes (about 3.3B parameters),
  ``bifurcation`` is the policy trained on the bifurcation suite (train.py; tools/sim):
  3 real action dims (dx, dy, dgrip), a 4-dim state in the prompt, one camera (the
  simulator's top view), sized to train on a 2-core CPU in minutes.
- ``ModelConfig.validate()`` raises ``ValueError`` on an inconsistent config; every registry
  entry is validated at import. The action expert must have the LM's depth, query-head count
  and head_dim (prefix and suffix attend jointly at every layer), and exactly one KV head.
- ``count_params(cfg)`` counts parameters analytically (no allocation) and equals the number of
  parameters of the modules built by ``pi05.Pi05Policy`` (tied lm_head counted once).
- ``estimate_flops(cfg)`` counts matmul and attention FLOPs (2 per multiply-add) for B = 1:
  the prefix pass of one observation and one Euler step of the expert. Norms, activations,
  softmax and RoPE are not counted.
- Pure Python: no torch import.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Dict, List, Tuple

from .prompt import STATE_INPUTS, STATE_TOKEN_VOCAB_SIZE

CAMERAS: Tuple[str, ...] = ("base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb")
ACTION_TOKENS: Tuple[str, ...] = ("per_step", "chunk")
# "pi05": the π0.5 layer structure (pi05.py: SigLIP + Gemma prefix, adaRMS Gemma expert).
# "chunk_mlp": π0.5's bundle contract around a plain flow-matching MLP (chunk_mlp.py): the
# prefix turns the prompt into a condition vector carried in K, the expert is an MLP; the
# ``expert`` GemmaConfig's width and depth are the MLP's, ``lm.head_dim`` the K width.
ARCHITECTURES: Tuple[str, ...] = ("pi05", "chunk_mlp")
TASK_ENCODINGS: Tuple[str, ...] = ("mean_tokens", "label_hash")
# Rows of the "label_hash" table: a prime, so the hash's residues spread evenly.
LABEL_HASH_ROWS = 4093


@dataclass(frozen=True)
class VisionConfig:
    """SigLIP-style vision tower (pre-LN ViT, no pooling head)."""

    width: int
    depth: int
    mlp_dim: int
    num_heads: int
    patch_size: int
    image_size: int
    layer_norm_eps: float = 1e-6

    @property
    def head_dim(self) -> int:
        return self.width // self.num_heads

    @property
    def grid(self) -> int:
        return self.image_size // self.patch_size

    @property
    def tokens_per_image(self) -> int:
        return self.grid * self.grid


@dataclass(frozen=True)
class GemmaConfig:
    """A Gemma decoder stack (prefix LM, or action expert with vocab_size 0)."""

    width: int
    depth: int
    mlp_dim: int
    num_heads: int
    head_dim: int
    num_kv_heads: int = 1
    vocab_size: int = 0
    rms_eps: float = 1e-6
    rope_theta: float = 10000.0


@dataclass(frozen=True)
class ModelConfig:
    """Everything the exporter and the manifest need to know about one model."""

    name: str
    display_name: str
    vision: VisionConfig
    lm: GemmaConfig
    expert: GemmaConfig
    max_tokens: int
    horizon: int = 50
    action_dim: int = 32
    real_action_dim: int = 7
    state_dim: int = 8
    default_num_steps: int = 10
    default_execute_steps: int = 10
    cameras: Tuple[str, ...] = CAMERAS
    dim_groups: Dict[str, List[int]] = field(
        default_factory=lambda: {"position": [0, 1, 2], "rotation": [3, 4, 5], "gripper": [6]}
    )
    state_input: str = "discrete_in_prompt"
    # How the expert sees the noisy chunk: "per_step" (π0.5's: one token per action row, H
    # tokens) or "chunk" (the whole [H, action_dim] chunk flattened into one token). A chunk
    # token costs 1/H of the per-step expert's compute per velocity evaluation, which is what
    # lets the bifurcation policy see tens of millions of training samples on a 2-core CPU.
    action_tokens: str = "per_step"
    architecture: str = "pi05"
    chunk_mlp_task_dim: int = 32  # "chunk_mlp": width of the task embedding in the condition
    # "chunk_mlp": how the prompt's text becomes the task embedding. "mean_tokens": the mean
    # of per-token embeddings (order-blind: labels that share most bytes land close together);
    # "label_hash": one learned row per distinct text, keyed by a fixed position-weighted hash
    # of the text tokens (as a task one-hot; an unseen prompt reads an untrained row).
    chunk_mlp_task_encoding: str = "mean_tokens"

    @property
    def action_token_count(self) -> int:
        """Tokens the expert runs: H for "per_step", 1 for "chunk"."""
        return self.horizon if self.action_tokens == "per_step" else 1

    @property
    def action_token_width(self) -> int:
        """Inputs of action_in_proj (= outputs of action_out_proj)."""
        return self.action_dim if self.action_tokens == "per_step" else self.horizon * self.action_dim

    @property
    def num_cameras(self) -> int:
        return len(self.cameras)

    @property
    def tokens_per_image(self) -> int:
        return self.vision.tokens_per_image

    @property
    def prefix_len(self) -> int:
        return self.num_cameras * self.tokens_per_image + self.max_tokens

    @property
    def num_layers(self) -> int:
        return self.lm.depth

    @property
    def head_dim(self) -> int:
        return self.lm.head_dim

    def validate(self) -> None:
        """Raise ValueError naming the first inconsistency."""
        v, lm, ex = self.vision, self.lm, self.expert
        if self.architecture not in ARCHITECTURES:
            raise ValueError(f"{self.name}: architecture must be one of {ARCHITECTURES}")
        if self.architecture == "chunk_mlp":
            self._validate_common()
            if self.state_input != "state_tokens":
                raise ValueError(f"{self.name}: chunk_mlp reads the state from state_tokens")
            if self.chunk_mlp_task_encoding not in TASK_ENCODINGS:
                raise ValueError(f"{self.name}: chunk_mlp_task_encoding must be one of {TASK_ENCODINGS}")
            if lm.depth != 1 or lm.head_dim < self.state_dim + self.chunk_mlp_task_dim:
                raise ValueError(f"{self.name}: chunk_mlp needs lm.depth 1 and lm.head_dim >= state_dim + task_dim")
            return
        if v.image_size % v.patch_size != 0:
            raise ValueError(f"{self.name}: image_size {v.image_size} not a multiple of patch {v.patch_size}")
        if v.width % v.num_heads != 0:
            raise ValueError(f"{self.name}: vision width {v.width} not divisible by {v.num_heads} heads")
        if ex.depth != lm.depth:
            raise ValueError(f"{self.name}: expert depth {ex.depth} != LM depth {lm.depth}")
        if ex.num_heads != lm.num_heads or ex.head_dim != lm.head_dim:
            raise ValueError(f"{self.name}: expert heads/head_dim must equal the LM's (joint attention)")
        if lm.num_kv_heads != 1 or ex.num_kv_heads != 1:
            raise ValueError(f"{self.name}: format 1 needs exactly one KV head")
        if lm.head_dim % 2 != 0:
            raise ValueError(f"{self.name}: head_dim must be even for split-half RoPE")
        if ex.width % 2 != 0:
            raise ValueError(f"{self.name}: expert width must be even (sinusoidal time embedding)")
        if lm.vocab_size <= 0:
            raise ValueError(f"{self.name}: LM vocab_size must be positive")
        self._validate_common()
        if self.state_input == "state_tokens" and lm.vocab_size < STATE_TOKEN_VOCAB_SIZE:
            raise ValueError(f"{self.name}: state_tokens needs an LM vocabulary of at least "
                             f"{STATE_TOKEN_VOCAB_SIZE} (bytes, then 256 state bins)")

    def _validate_common(self) -> None:
        if self.vision.image_size % self.vision.patch_size != 0:
            raise ValueError(f"{self.name}: image_size {self.vision.image_size} not a multiple of patch "
                             f"{self.vision.patch_size}")
        if not 1 <= self.real_action_dim <= self.action_dim:
            raise ValueError(f"{self.name}: need 1 <= real_action_dim <= action_dim")
        if not 1 <= self.default_execute_steps <= self.horizon:
            raise ValueError(f"{self.name}: need 1 <= default_execute_steps <= horizon")
        if self.default_num_steps < 1:
            raise ValueError(f"{self.name}: default_num_steps must be >= 1")
        if self.action_tokens not in ACTION_TOKENS:
            raise ValueError(f"{self.name}: action_tokens must be one of {ACTION_TOKENS}")
        if self.state_input not in STATE_INPUTS:
            raise ValueError(f"{self.name}: state_input must be one of {STATE_INPUTS}")
        for group, dims in self.dim_groups.items():
            if not dims or any(not 0 <= d < self.real_action_dim for d in dims):
                raise ValueError(f"{self.name}: dim_groups[{group!r}] must index real dims")


def _tiny() -> ModelConfig:
    return ModelConfig(
        name="tiny",
        display_name="pi05-tiny",
        vision=VisionConfig(width=32, depth=1, mlp_dim=64, num_heads=2, patch_size=14, image_size=56),
        lm=GemmaConfig(width=64, depth=2, mlp_dim=128, num_heads=2, head_dim=16, vocab_size=512),
        expert=GemmaConfig(width=32, depth=2, mlp_dim=64, num_heads=2, head_dim=16),
        max_tokens=128,  # room for the π0.5 prompt with 8 discretized state values, byte-tokenized
    )


def _pi05_small() -> ModelConfig:
    return ModelConfig(
        name="pi05-small",
        display_name="pi05-small",
        vision=VisionConfig(width=384, depth=6, mlp_dim=1536, num_heads=6, patch_size=14, image_size=224),
        lm=GemmaConfig(width=1024, depth=6, mlp_dim=5120, num_heads=4, head_dim=128, vocab_size=16384),
        expert=GemmaConfig(width=384, depth=6, mlp_dim=1536, num_heads=4, head_dim=128),
        max_tokens=200,
    )


def _pi05() -> ModelConfig:
    return ModelConfig(
        name="pi05",
        display_name="pi05",
        vision=VisionConfig(width=1152, depth=27, mlp_dim=4304, num_heads=16, patch_size=14, image_size=224),
        lm=GemmaConfig(width=2048, depth=18, mlp_dim=16384, num_heads=8, head_dim=256, vocab_size=257152),
        expert=GemmaConfig(width=1024, depth=18, mlp_dim=4096, num_heads=8, head_dim=256),
        max_tokens=200,
    )


def _bifurcation() -> ModelConfig:
    # Sized so that a sample is cheap enough for tens of millions of them in the 2-hour CPU
    # training budget (docs/benchmark.md): what π0.5 keeps and drops here.
    # - The prompt is π0.5's form, "Task: <short label>, State: <bins>;\nAction: ", with each
    #   state bin as one token ("state_tokens": ids 259–514 after the byte tokenizer's 259),
    #   bins taken over the simulator's workspace (train.py, --state-bounds workspace).
    # - One camera, the simulator's top view at 16 pixels: a single patch token (it was 16 at
    #   64 pixels). The state tokens say where the effector is to 1/128 of the square; the
    #   picture adds the obstacles' layout cheaply, and it is what seam-eval sends by default.
    # - A 2-layer prefix LM (with one KV head per layer, as π0.5's) and a 2-layer adaRMS
    #   expert that attends to its K/V, but the expert reads the noisy chunk as ONE token
    #   ("chunk"), not one token per row: 1/H of the compute per velocity evaluation.
    # - H = 30: the tail after K = 10 still covers SEAM's default window M = 20.
    return ModelConfig(
        name="bifurcation",
        display_name="pi05-bifurcation",
        vision=VisionConfig(width=32, depth=1, mlp_dim=64, num_heads=2, patch_size=16, image_size=16),
        lm=GemmaConfig(width=64, depth=2, mlp_dim=128, num_heads=2, head_dim=32,
                       vocab_size=STATE_TOKEN_VOCAB_SIZE),
        expert=GemmaConfig(width=256, depth=2, mlp_dim=512, num_heads=2, head_dim=32),
        max_tokens=52,  # "Task: pick place two pillars, State: ....;\nAction: " with BOS
        horizon=30,
        action_dim=4,
        real_action_dim=3,
        state_dim=4,
        default_num_steps=10,
        default_execute_steps=10,
        cameras=("base_0_rgb",),
        dim_groups={"position": [0, 1], "gripper": [2]},
        state_input="state_tokens",
        action_tokens="chunk",
    )


def _bifurcation_mlp() -> ModelConfig:
    # The bifurcation policy as a chunk MLP (chunk_mlp.py): the bundle contract, the prompt
    # and the chunk of ``bifurcation``, with the transformer replaced by a 4 × 512 MLP that
    # reads [noisy chunk, state from the state tokens, task embedding, t]. lm.head_dim 64 is
    # the width of K that carries the 36-wide condition; the camera slot is never read.
    base = _bifurcation()
    return replace(
        base,
        name="bifurcation-mlp",
        display_name="pi05-contract-bifurcation-mlp",
        vision=VisionConfig(width=32, depth=1, mlp_dim=64, num_heads=2, patch_size=16, image_size=16),
        lm=GemmaConfig(width=64, depth=1, mlp_dim=0, num_heads=1, head_dim=64, vocab_size=STATE_TOKEN_VOCAB_SIZE),
        expert=GemmaConfig(width=512, depth=4, mlp_dim=0, num_heads=1, head_dim=64),
        action_tokens="chunk",
        architecture="chunk_mlp",
        chunk_mlp_task_dim=32,
    )


def _bifurcation_label_mlp() -> ModelConfig:
    # bifurcation-mlp with the task keyed on the whole label (a learned row per distinct
    # prompt text) instead of a mean of token embeddings: what the reference ceiling's task
    # one-hot gives, read through the prompt.
    return replace(_bifurcation_mlp(), name="bifurcation-label-mlp", display_name="pi05-contract-bifurcation-label-mlp",
                   chunk_mlp_task_encoding="label_hash")


def _bifurcation_label_mlp_h50() -> ModelConfig:
    # bifurcation-label-mlp at the paper's geometry: H = 50 with N = 10 and K = 10, so the
    # overlap is L = 40 rows and SEAM's M = 20 guides half of it, as on LIBERO-10, instead of
    # the whole overlap as at H = 30.
    return replace(_bifurcation_label_mlp(), name="bifurcation-label-mlp-h50",
                   display_name="pi05-contract-bifurcation-label-mlp-h50", horizon=50)


CONFIGS: Dict[str, ModelConfig] = {c.name: c for c in (_tiny(), _pi05_small(), _pi05(), _bifurcation(),
                                                       _bifurcation_mlp(), _bifurcation_label_mlp(),
                                                       _bifurcation_label_mlp_h50())}
for _cfg in CONFIGS.values():
    _cfg.validate()


def get_config(name: str) -> ModelConfig:
    """The registry entry, or ValueError listing the known names."""
    try:
        return CONFIGS[name]
    except KeyError:
        raise ValueError(f"unknown config {name!r}; known: {sorted(CONFIGS)}") from None


# ----------------------------------------------------------------------------- parameters


def _linear(n_in: int, n_out: int, bias: bool) -> int:
    return n_in * n_out + (n_out if bias else 0)


def _vision_params(v: VisionConfig) -> int:
    w = v.width
    embed = _linear(3 * v.patch_size * v.patch_size, w, True) + v.tokens_per_image * w
    layer = (
        2 * w  # layer_norm1
        + 4 * _linear(w, w, True)  # q, k, v, out_proj
        + 2 * w  # layer_norm2
        + _linear(w, v.mlp_dim, True)
        + _linear(v.mlp_dim, w, True)
    )
    return embed + v.depth * layer + 2 * w  # post_layernorm


def _gemma_attn_mlp_params(g: GemmaConfig) -> int:
    w, q = g.width, g.num_heads * g.head_dim
    kv = g.num_kv_heads * g.head_dim
    return _linear(w, q, False) + 2 * _linear(w, kv, False) + _linear(q, w, False) + 3 * w * g.mlp_dim


def _lm_params(g: GemmaConfig) -> int:
    layer = _gemma_attn_mlp_params(g) + 2 * g.width  # two RMSNorm weights
    return g.vocab_size * g.width + g.depth * layer + g.width  # final norm


def _adarms_params(width: int) -> int:
    return _linear(width, 3 * width, True)


def _expert_params(cfg: ModelConfig) -> int:
    g = cfg.expert
    w = g.width
    layer = _gemma_attn_mlp_params(g) + 2 * _adarms_params(w)
    stack = g.depth * layer + _adarms_params(w)
    top = (
        _linear(cfg.action_token_width, w, True)  # action_in_proj
        + _linear(w, cfg.action_token_width, True)  # action_out_proj
        + 2 * _linear(w, w, True)  # time_mlp_in, time_mlp_out
    )
    return stack + top


def _chunk_mlp_params(cfg: ModelConfig) -> Dict[str, int]:
    rows = 259 if cfg.chunk_mlp_task_encoding == "mean_tokens" else LABEL_HASH_ROWS
    prefix = rows * cfg.chunk_mlp_task_dim  # the task embedding table (chunk_mlp.ConditionPrefix)
    n_in = cfg.horizon * cfg.real_action_dim + cfg.state_dim + cfg.chunk_mlp_task_dim + 64
    expert = 0
    for _ in range(cfg.expert.depth):
        expert += _linear(n_in, cfg.expert.width, True)
        n_in = cfg.expert.width
    expert += _linear(n_in, cfg.horizon * cfg.real_action_dim, True)
    return {"vision": 0, "projector": 0, "language_model": prefix, "prefix": prefix, "expert": expert,
            "total": prefix + expert}


def count_params(cfg: ModelConfig) -> Dict[str, int]:
    """Analytic parameter counts: vision, projector, language_model, prefix, expert, total."""
    if cfg.architecture == "chunk_mlp":
        return _chunk_mlp_params(cfg)
    vision = _vision_params(cfg.vision)
    projector = _linear(cfg.vision.width, cfg.lm.width, True)
    lm = _lm_params(cfg.lm)
    prefix = vision + projector + lm
    expert = _expert_params(cfg)
    return {
        "vision": vision,
        "projector": projector,
        "language_model": lm,
        "prefix": prefix,
        "expert": expert,
        "total": prefix + expert,
    }


# ----------------------------------------------------------------------------- FLOPs


def _mm(m: int, k: int, n: int) -> int:
    """FLOPs of an [m, k] x [k, n] matmul."""
    return 2 * m * k * n


def estimate_flops(cfg: ModelConfig) -> Dict[str, int]:
    """Matmul + attention FLOPs for B = 1.

    Keys: ``vision`` (all cameras), ``projector``, ``language_model``, ``prefix`` (their sum,
    one observation), ``expert_step`` (one velocity evaluation), ``chunk`` (prefix +
    default_num_steps expert steps).
    """
    if cfg.architecture == "chunk_mlp":
        # An embedding lookup for the prefix; the MLP's matmuls for a velocity evaluation.
        step = 2 * (count_params(cfg)["expert"])
        return {"vision": 0, "projector": 0, "language_model": 0, "prefix": 0, "expert_step": step,
                "chunk": cfg.default_num_steps * step}
    v, lm, ex = cfg.vision, cfg.lm, cfg.expert
    n = v.tokens_per_image
    per_image = _mm(n, 3 * v.patch_size * v.patch_size, v.width)
    per_image += v.depth * (
        4 * _mm(n, v.width, v.width)  # q, k, v, out
        + 2 * _mm(n, v.width, n)  # scores and probs @ V over all heads
        + _mm(n, v.width, v.mlp_dim)
        + _mm(n, v.mlp_dim, v.width)
    )
    vision = cfg.num_cameras * per_image
    projector = cfg.num_cameras * _mm(n, v.width, lm.width)

    p = cfg.prefix_len
    q_dim, kv_dim = lm.num_heads * lm.head_dim, lm.num_kv_heads * lm.head_dim
    kv_only = 2 * _mm(p, lm.width, kv_dim)
    full_layer = (
        _mm(p, lm.width, q_dim)
        + kv_only
        + 2 * _mm(p, q_dim, p)  # scores + probs @ V (all query heads)
        + _mm(p, q_dim, lm.width)
        + 3 * _mm(p, lm.width, lm.mlp_dim)
    )
    # The last LM layer contributes only its K/V to the cache.
    language_model = (lm.depth - 1) * full_layer + kv_only
    prefix = vision + projector + language_model

    h, w = cfg.action_token_count, ex.width
    eq_dim, ekv_dim = ex.num_heads * ex.head_dim, ex.num_kv_heads * ex.head_dim
    keys = p + h
    expert_layer = (
        _mm(h, w, eq_dim)
        + 2 * _mm(h, w, ekv_dim)
        + 2 * _mm(h, eq_dim, keys)
        + _mm(h, eq_dim, w)
        + 3 * _mm(h, w, ex.mlp_dim)
        + 2 * _mm(1, w, 3 * w)  # adaRMS modulation of both norms (once per row)
    )
    expert_step = (
        ex.depth * expert_layer
        + _mm(1, w, 3 * w)  # final adaRMS
        + 2 * _mm(1, w, w)  # time MLP
        + _mm(h, cfg.action_token_width, w)  # action_in_proj
        + _mm(h, w, cfg.action_token_width)  # action_out_proj
    )
    return {
        "vision": vision,
        "projector": projector,
        "language_model": language_model,
        "prefix": prefix,
        "expert_step": expert_step,
        "chunk": prefix + cfg.default_num_steps * expert_step,
    }
