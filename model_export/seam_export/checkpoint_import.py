"""Import a real π0.5 checkpoint (openpi PyTorch or LeRobot safetensors) into a SEAM bundle.

Contract
- ``import_checkpoint(checkpoint, asset_id, tokenizer, profile, out, config=None,
  layout="auto", norm="quantile", dtype="float32", strict=False, name=None, log=None)``
  reads ``<checkpoint>/model.safetensors`` (``checkpoint`` may also name the .safetensors
  file itself; the assets are then looked up beside it) with safetensors_io (one tensor at
  a time), maps its keys onto pi05.Pi05Policy's names, checks every shape against the
  config, loads the weights into a float32 policy whose horizon, real_action_dim,
  state_dim, default_execute_steps, dim_groups and cameras come from the robot profile,
  and writes the bundle with export.write_bundle (``dtype`` "bfloat16" is passed on to it).
  The bundle also holds ``tokenizer.model`` (a copy of ``tokenizer``), and its manifest
  carries ``tokenizer`` {type sentencepiece, path, sha256}, the profile's
  ``camera_sources`` (slot -> robot camera name or null) and ``source`` (where it came
  from). Returns ``(manifest, KeyReport)``.
- Bad input raises ``CheckpointImportError`` (a ValueError) with the reason; malformed
  safetensors raise safetensors_io.SafetensorsError (also a ValueError). The CLI prints the
  reason on stderr and exits 2; success exits 0. Progress stages with wall times go to stdout.
- Key checks (``KeyReport``, also printed): ``missing`` (a parameter the model needs that
  the checkpoint lacks), ``unexpected`` (a checkpoint tensor the model has no place for),
  ``wrong_shape`` (name, shape in the file, shape the config needs), ``ignored`` (tensors
  known to be unused by π0.5 inference, see below), and the tied LM head. Missing or
  wrong-shape keys always fail (the model would be wrong); unexpected keys fail only with
  ``strict``, otherwise they are a warning.
- Tied LM head (``paligemma_with_expert.paligemma.lm_head.weight``): absent is fine; equal
  to ``embed_tokens`` is fine; present while ``embed_tokens`` is absent, it is used as
  ``embed_tokens`` (openpi dedups the tied pair on save and may keep either name; LeRobot
  copies lm_head into embed_tokens on load); present and different is an error with
  ``strict``, a warning otherwise (embed_tokens is used: the prefix never reads the head).
- Config: ``config`` by name, else inferred from the shapes of a few signature tensors
  (embedding, patch embedding, expert adaRMS dense, action projection, layer counts)
  against every registered config; the real π0.5 sizes give ``pi05``. No match is an error
  asking for ``--config``.
- Normalization (``<checkpoint dir>/assets/<asset_id>/norm_stats.json``, shaped
  ``{"norm_stats": {"state"|"actions": {"mean", "std", "q01", "q99"}}}``): ``quantile``
  writes q01/q99, ``mean_std`` writes mean/std (x_norm = (x − mean)/(std + 1e-6)). Stats
  longer than the profile's dims (real_action_dim for actions, state_dim for state) are cut
  to them; shorter, non-finite, q99 < q01 or std < 0 is an error naming the field.
- Robot profiles (``model_export/profiles/<name>.json`` or a path): see ``load_profile``.

Key mapping. The rules come from /work/shared/reference/pi05-architecture.md (gathered from
openpi's and LeRobot's public sources; we cannot download a real checkpoint to test them):
our module tree already uses openpi's PyTorch names, so "openpi" is the identity.

| layout  | checkpoint key                                                | our key |
| ---     | ---                                                           | --- |
| openpi  | ``K``                                                         | ``K`` (exactly as pi05.py names it) |
| lerobot | ``model.K``                                                   | ``K`` (the prefix LeRobot's PI05Policy adds; tolerated if absent) |
| lerobot | ``…paligemma.language_model.model.X`` (older transformers)    | ``…paligemma.model.language_model.X`` |
| lerobot | ``…paligemma.language_model.lm_head.weight``                  | ``…paligemma.lm_head.weight`` |
| lerobot | ``…paligemma.vision_tower.X``                                 | ``…paligemma.model.vision_tower.X`` |
| lerobot | ``…paligemma.multi_modal_projector.X``                        | ``…paligemma.model.multi_modal_projector.X`` |
| lerobot | ``action_time_mlp_in.X`` / ``action_time_mlp_out.X``          | ``time_mlp_in.X`` / ``time_mlp_out.X`` (LeRobot's own rename) |
| both    | ``paligemma_with_expert.gemma_expert.lm_head.weight``         | ignored: the expert is a GemmaForCausalLM whose head π0.5 never uses |

(``…`` is ``paligemma_with_expert.paligemma``.) ``auto`` picks "lerobot" when any key starts
with ``model.`` or uses an older transformers name above, else "openpi". Two checkpoint
keys mapping onto one of ours is an error naming both.
"""

import os

if __name__ == "__main__":
    from .cli_env import prepare_process

    prepare_process()

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import inspect  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter, OrderedDict  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple  # noqa: E402

import torch  # noqa: E402

from .config import CAMERAS, CONFIGS, ModelConfig, get_config  # noqa: E402
from .export import write_bundle  # noqa: E402
from .manifest import sha256_file, write_manifest  # noqa: E402
from .pi05 import Pi05Policy  # noqa: E402
from .safetensors_io import SafetensorsFile  # noqa: E402

LAYOUTS = ("auto", "openpi", "lerobot")
NORM_MODES = ("quantile", "mean_std")
DTYPES = ("float32", "bfloat16")
CHECKPOINT_FILE = "model.safetensors"
NORM_STATS_FILE = "norm_stats.json"
TOKENIZER_FILE = "tokenizer.model"
PROFILES_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "profiles")

LEROBOT_PREFIX = "model."
_PG = "paligemma_with_expert.paligemma."
VISION_PREFIX = _PG + "model.vision_tower.vision_model."
PROJECTOR_PREFIX = _PG + "model.multi_modal_projector.linear."
LM_PREFIX = _PG + "model.language_model."
EXPERT_PREFIX = "paligemma_with_expert.gemma_expert.model."
EMBED_KEY = LM_PREFIX + "embed_tokens.weight"
LM_HEAD_KEY = _PG + "lm_head.weight"
# Renames of the older transformers PaliGemma naming (and LeRobot's own), first match wins.
LEGACY_RENAMES: Tuple[Tuple[str, str], ...] = (
    (_PG + "language_model.model.", _PG + "model.language_model."),
    (_PG + "language_model.lm_head.", _PG + "lm_head."),
    (_PG + "vision_tower.", _PG + "model.vision_tower."),
    (_PG + "multi_modal_projector.", _PG + "model.multi_modal_projector."),
    ("action_time_mlp_in.", "time_mlp_in."),
    ("action_time_mlp_out.", "time_mlp_out."),
)
IGNORED_KEYS = ("paligemma_with_expert.gemma_expert.lm_head.weight",)
NORM_EPSILON = 1e-6


class CheckpointImportError(ValueError):
    """The checkpoint, its assets, the tokenizer or the profile cannot make a valid bundle."""


# ----------------------------------------------------------------------------- key layout


def detect_layout(names: Sequence[str]) -> str:
    for name in names:
        if name.startswith(LEROBOT_PREFIX):
            return "lerobot"
        if any(name.startswith(old) for old, _ in LEGACY_RENAMES):
            return "lerobot"
    return "openpi"


def canonical_name(name: str, layout: str) -> str:
    """Our key for a checkpoint key under ``layout`` ("openpi" or "lerobot")."""
    if layout == "openpi":
        return name
    if layout != "lerobot":
        raise ValueError(f"layout must be 'openpi' or 'lerobot', got {layout!r}")
    if name.startswith(LEROBOT_PREFIX):
        name = name[len(LEROBOT_PREFIX):]
    for old, new in LEGACY_RENAMES:
        if name.startswith(old):
            return new + name[len(old):]
    return name


def expected_shapes(cfg: ModelConfig) -> "OrderedDict[str, Tuple[int, ...]]":
    """Every parameter Pi05Policy(cfg) loads, with its shape, computed without allocating.

    The tied lm_head is not listed (it is embed_tokens); the test suite checks this table
    against a built policy's state_dict.
    """
    v, lm, ex = cfg.vision, cfg.lm, cfg.expert
    shapes: "OrderedDict[str, Tuple[int, ...]]" = OrderedDict()

    def linear(prefix: str, n_in: int, n_out: int, bias: bool) -> None:
        shapes[prefix + "weight"] = (n_out, n_in)
        if bias:
            shapes[prefix + "bias"] = (n_out,)

    vw = v.width
    shapes[VISION_PREFIX + "embeddings.patch_embedding.weight"] = (vw, 3, v.patch_size, v.patch_size)
    shapes[VISION_PREFIX + "embeddings.patch_embedding.bias"] = (vw,)
    shapes[VISION_PREFIX + "embeddings.position_embedding.weight"] = (v.tokens_per_image, vw)
    for i in range(v.depth):
        layer = f"{VISION_PREFIX}encoder.layers.{i}."
        for norm in ("layer_norm1", "layer_norm2"):
            shapes[f"{layer}{norm}.weight"] = (vw,)
            shapes[f"{layer}{norm}.bias"] = (vw,)
        for proj in ("q_proj", "k_proj", "v_proj", "out_proj"):
            linear(f"{layer}self_attn.{proj}.", vw, vw, True)
        linear(f"{layer}mlp.fc1.", vw, v.mlp_dim, True)
        linear(f"{layer}mlp.fc2.", v.mlp_dim, vw, True)
    shapes[VISION_PREFIX + "post_layernorm.weight"] = (vw,)
    shapes[VISION_PREFIX + "post_layernorm.bias"] = (vw,)
    linear(PROJECTOR_PREFIX, vw, lm.width, True)

    def attention_mlp(layer: str, g) -> None:
        q, kv = g.num_heads * g.head_dim, g.num_kv_heads * g.head_dim
        linear(f"{layer}self_attn.q_proj.", g.width, q, False)
        linear(f"{layer}self_attn.k_proj.", g.width, kv, False)
        linear(f"{layer}self_attn.v_proj.", g.width, kv, False)
        linear(f"{layer}self_attn.o_proj.", q, g.width, False)
        linear(f"{layer}mlp.gate_proj.", g.width, g.mlp_dim, False)
        linear(f"{layer}mlp.up_proj.", g.width, g.mlp_dim, False)
        linear(f"{layer}mlp.down_proj.", g.mlp_dim, g.width, False)

    shapes[EMBED_KEY] = (lm.vocab_size, lm.width)
    for i in range(lm.depth):
        layer = f"{LM_PREFIX}layers.{i}."
        shapes[f"{layer}input_layernorm.weight"] = (lm.width,)
        attention_mlp(layer, lm)
        shapes[f"{layer}post_attention_layernorm.weight"] = (lm.width,)
    shapes[LM_PREFIX + "norm.weight"] = (lm.width,)

    for i in range(ex.depth):
        layer = f"{EXPERT_PREFIX}layers.{i}."
        linear(f"{layer}input_layernorm.dense.", ex.width, 3 * ex.width, True)
        attention_mlp(layer, ex)
        linear(f"{layer}post_attention_layernorm.dense.", ex.width, 3 * ex.width, True)
    linear(EXPERT_PREFIX + "norm.dense.", ex.width, 3 * ex.width, True)
    linear("action_in_proj.", cfg.action_dim, ex.width, True)
    linear("action_out_proj.", ex.width, cfg.action_dim, True)
    linear("time_mlp_in.", ex.width, ex.width, True)
    linear("time_mlp_out.", ex.width, ex.width, True)
    return shapes


def _layer_count(canonical: Sequence[str], prefix: str) -> int:
    pattern = re.compile(re.escape(prefix) + r"(\d+)\.")
    indices = {int(m.group(1)) for m in map(pattern.match, canonical) if m}
    return max(indices) + 1 if indices else 0


def _signature(shapes: Dict[str, Tuple[int, ...]]) -> Dict[str, Any]:
    """What identifies a config: a few tensor shapes and the three layer counts."""
    keys = (
        EMBED_KEY,
        VISION_PREFIX + "embeddings.patch_embedding.weight",
        VISION_PREFIX + "embeddings.position_embedding.weight",
        EXPERT_PREFIX + "layers.0.input_layernorm.dense.weight",
        LM_PREFIX + "layers.0.self_attn.k_proj.weight",
        LM_PREFIX + "layers.0.mlp.gate_proj.weight",
        "action_in_proj.weight",
    )
    names = list(shapes)
    sig: Dict[str, Any] = {k: shapes.get(k) for k in keys}
    sig["vision layers"] = _layer_count(names, VISION_PREFIX + "encoder.layers.")
    sig["LM layers"] = _layer_count(names, LM_PREFIX + "layers.")
    sig["expert layers"] = _layer_count(names, EXPERT_PREFIX + "layers.")
    return sig


def infer_config(shapes: Dict[str, Tuple[int, ...]]) -> ModelConfig:
    """The registered config whose signature the checkpoint's (our-named) shapes match."""
    found = _signature(shapes)
    for cfg in CONFIGS.values():
        if _signature(expected_shapes(cfg)) == found:
            return cfg
    described = ", ".join(f"{k}={v}" for k, v in found.items())
    raise CheckpointImportError(
        f"the checkpoint's shapes match no known config ({described}); pass --config NAME "
        f"(known: {sorted(CONFIGS)})"
    )


# ----------------------------------------------------------------------------- the report


@dataclass
class KeyReport:
    """What the key check found. Names: ours for missing, the checkpoint's for the rest."""

    layout: str
    config: str
    missing: List[str] = field(default_factory=list)
    unexpected: List[str] = field(default_factory=list)
    wrong_shape: List[Tuple[str, Tuple[int, ...], Tuple[int, ...]]] = field(default_factory=list)
    ignored: List[str] = field(default_factory=list)
    renamed: int = 0
    lm_head: str = "absent"  # absent | tied | used-as-embed_tokens | mismatch
    dtypes: Dict[str, int] = field(default_factory=dict)
    warnings: List[str] = field(default_factory=list)

    def errors(self, strict: bool) -> List[str]:
        out = [f"missing key {k}" for k in self.missing]
        out += [
            f"wrong shape {k}: checkpoint {list(got)}, config needs {list(want)}" for k, got, want in self.wrong_shape
        ]
        if strict:
            out += [f"unexpected key {k}" for k in self.unexpected]
            if self.lm_head == "mismatch":
                out.append(f"{LM_HEAD_KEY} differs from {EMBED_KEY} (the LM head must be tied)")
        return out

    def format(self, with_warnings: bool = True) -> str:
        dtype_text = ", ".join(f"{n} {d}" for d, n in sorted(self.dtypes.items()))
        lines = [
            f"layout {self.layout}, config {self.config}, tensors: {dtype_text or 'none'}; "
            f"{self.renamed} renamed; lm_head {self.lm_head}"
        ]
        for title, items in (
            ("missing", self.missing),
            ("unexpected", self.unexpected),
            ("ignored (unused by π0.5 inference)", self.ignored),
        ):
            lines.append(f"{title}: {len(items)}")
            lines += [f"  {k}" for k in items]
        lines.append(f"wrong shape: {len(self.wrong_shape)}")
        lines += [f"  {k}: checkpoint {list(got)}, config needs {list(want)}" for k, got, want in self.wrong_shape]
        if with_warnings:
            lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)


@dataclass
class KeyPlan:
    """Where each of our parameters comes from in the checkpoint."""

    report: KeyReport
    cfg: ModelConfig
    sources: Dict[str, str]  # our key -> checkpoint key
    lm_head_source: Optional[str]  # checkpoint key of the tied head, if present


def plan_keys(
    infos: Dict[str, Tuple[Tuple[int, ...], str]],
    layout: str = "auto",
    config: Optional[str] = None,
) -> KeyPlan:
    """Map and check keys. ``infos``: checkpoint key -> (shape, safetensors dtype)."""
    if layout not in LAYOUTS:
        raise CheckpointImportError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    names = list(infos)
    resolved = detect_layout(names) if layout == "auto" else layout
    by_canonical: Dict[str, str] = {}
    renamed = 0
    for name in names:
        ours = canonical_name(name, resolved)
        if ours in by_canonical:
            raise CheckpointImportError(
                f"checkpoint keys {by_canonical[ours]!r} and {name!r} both map to {ours!r}"
            )
        by_canonical[ours] = name
        renamed += ours != name
    lm_head_source = by_canonical.pop(LM_HEAD_KEY, None)
    ignored = sorted(by_canonical.pop(k) for k in IGNORED_KEYS if k in by_canonical)
    shapes = {ours: tuple(infos[src][0]) for ours, src in by_canonical.items()}
    lm_head = "absent"
    if lm_head_source is not None:
        if EMBED_KEY in by_canonical:
            lm_head = "tied"  # confirmed (or refuted) against the values at load time
        else:
            by_canonical[EMBED_KEY] = lm_head_source
            shapes[EMBED_KEY] = tuple(infos[lm_head_source][0])
            lm_head = "used-as-embed_tokens"
    cfg = get_config(config) if config else infer_config(shapes)
    want = expected_shapes(cfg)
    report = KeyReport(
        layout=resolved,
        config=cfg.name,
        renamed=renamed,
        lm_head=lm_head,
        ignored=ignored,
        dtypes=dict(Counter(dtype for _, dtype in infos.values())),
    )
    report.missing = [k for k in want if k not in by_canonical]
    report.unexpected = sorted(src for ours, src in by_canonical.items() if ours not in want)
    for ours, need in want.items():
        if ours in by_canonical and shapes[ours] != need:
            report.wrong_shape.append((by_canonical[ours], shapes[ours], need))
    if lm_head == "tied" and tuple(infos[lm_head_source][0]) != want[EMBED_KEY]:
        report.wrong_shape.append((lm_head_source, tuple(infos[lm_head_source][0]), want[EMBED_KEY]))
    if report.unexpected:
        report.warnings.append(f"{len(report.unexpected)} unexpected key(s) are not loaded")
    sources = {ours: src for ours, src in by_canonical.items() if ours in want}
    return KeyPlan(report, cfg, sources, lm_head_source)


# ----------------------------------------------------------------------------- profile


def load_profile(spec: str) -> Dict[str, Any]:
    """A robot profile by name (profiles/<name>.json) or path, checked.

    Fields: ``name``; ``cameras`` = [{"slot": one of config.CAMERAS, "source": robot
    camera name or null}] in slot order; ``real_action_dim``, ``state_dim``, ``horizon``,
    ``default_execute_steps`` (ints); ``dim_groups`` {name: [dims]}. Other fields
    (``description``, ``notes``) are documentation.
    """
    path = spec if (os.sep in spec or spec.endswith(".json")) else os.path.join(PROFILES_DIR, f"{spec}.json")
    if not os.path.isfile(path):
        listed = os.listdir(PROFILES_DIR) if os.path.isdir(PROFILES_DIR) else []
        known = sorted(f[: -len(".json")] for f in listed if f.endswith(".json"))
        raise CheckpointImportError(f"profile {spec!r}: no file {path} (built-in profiles: {known})")
    try:
        with open(path) as f:
            profile = json.load(f)
    except json.JSONDecodeError as e:
        raise CheckpointImportError(f"profile {path}: not valid JSON: {e}") from None

    def fail(what: str) -> CheckpointImportError:
        return CheckpointImportError(f"profile {path}: {what}")

    if not isinstance(profile, dict):
        raise fail("must hold a JSON object")
    if not isinstance(profile.get("name"), str) or not profile["name"]:
        raise fail("'name' must be a non-empty string")
    for key in ("real_action_dim", "state_dim", "horizon", "default_execute_steps"):
        value = profile.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or value < (0 if key == "state_dim" else 1):
            raise fail(f"{key!r} must be a positive int, got {value!r}")
    if profile["default_execute_steps"] > profile["horizon"]:
        raise fail("'default_execute_steps' must be <= 'horizon'")
    cameras = profile.get("cameras")
    if not isinstance(cameras, list) or not cameras:
        raise fail("'cameras' must be a non-empty list of {slot, source}")
    slots = []
    for i, cam in enumerate(cameras):
        if not isinstance(cam, dict) or cam.get("slot") not in CAMERAS:
            raise fail(f"cameras[{i}].slot must be one of {list(CAMERAS)}")
        if cam.get("source") is not None and not isinstance(cam["source"], str):
            raise fail(f"cameras[{i}].source must be a string or null")
        slots.append(cam["slot"])
    if len(set(slots)) != len(slots):
        raise fail("camera slots must be distinct")
    groups = profile.get("dim_groups")
    if not isinstance(groups, dict):
        raise fail("'dim_groups' must be an object")
    for group, dims in groups.items():
        if not isinstance(dims, list) or not dims or not all(
            isinstance(d, int) and 0 <= d < profile["real_action_dim"] for d in dims
        ):
            raise fail(f"dim_groups[{group!r}] must list dims in [0, real_action_dim)")
    profile["path"] = path
    return profile


def apply_profile(cfg: ModelConfig, profile: Dict[str, Any]) -> ModelConfig:
    """``cfg`` with the robot's dims, horizon, K, dim groups and camera slots."""
    if profile["real_action_dim"] > cfg.action_dim:
        raise CheckpointImportError(
            f"profile {profile['name']!r}: real_action_dim {profile['real_action_dim']} exceeds the "
            f"model's action_dim {cfg.action_dim}"
        )
    profiled = dataclasses.replace(
        cfg,
        horizon=profile["horizon"],
        real_action_dim=profile["real_action_dim"],
        state_dim=profile["state_dim"],
        default_execute_steps=profile["default_execute_steps"],
        dim_groups={k: list(v) for k, v in profile["dim_groups"].items()},
        cameras=tuple(c["slot"] for c in profile["cameras"]),
    )
    profiled.validate()
    return profiled


# ----------------------------------------------------------------------------- norm stats


def load_norm_stats(path: str, mode: str, action_dims: int, state_dims: int) -> Dict[str, Any]:
    """The manifest's ``normalization`` object from an openpi norm_stats.json."""
    if mode not in NORM_MODES:
        raise CheckpointImportError(f"--norm must be one of {NORM_MODES}, got {mode!r}")
    if not os.path.isfile(path):
        assets = os.path.dirname(os.path.dirname(path))
        known = sorted(os.listdir(assets)) if os.path.isdir(assets) else []
        raise CheckpointImportError(f"no norm stats at {path} (asset ids under {assets}: {known})")
    try:
        with open(path) as f:
            doc = json.load(f)
    except json.JSONDecodeError as e:
        raise CheckpointImportError(f"{path}: not valid JSON: {e}") from None
    stats = doc.get("norm_stats") if isinstance(doc, dict) else None
    if not isinstance(stats, dict):
        raise CheckpointImportError(f"{path}: needs a 'norm_stats' object")
    fields = ("q01", "q99") if mode == "quantile" else ("mean", "std")
    out: Dict[str, Any] = {"mode": mode}
    for key, dims in (("state", state_dims), ("actions", action_dims)):
        entry = stats.get(key)
        if not isinstance(entry, dict):
            raise CheckpointImportError(f"{path}: norm_stats.{key} is missing")
        cut: Dict[str, List[float]] = {}
        for name in fields:
            where = f"{path}: norm_stats.{key}.{name}"
            values = entry.get(name)
            if values is None:
                hint = " (try --norm mean_std)" if mode == "quantile" else ""
                raise CheckpointImportError(f"{where} is missing{hint}")
            if not isinstance(values, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in values
            ):
                raise CheckpointImportError(f"{where} must be a list of numbers")
            if len(values) < dims:
                raise CheckpointImportError(f"{where} has {len(values)} entries but the profile needs {dims}")
            values = [float(v) for v in values[:dims]]
            if not all(math.isfinite(v) for v in values):
                raise CheckpointImportError(f"{where} must be finite")
            cut[name] = values
        if mode == "quantile":
            bad = [i for i, (lo, hi) in enumerate(zip(cut["q01"], cut["q99"])) if hi < lo]
            if bad:
                raise CheckpointImportError(f"{path}: norm_stats.{key}.q99 < q01 in dims {bad}")
        elif any(s < 0 for s in cut["std"]):
            raise CheckpointImportError(f"{path}: norm_stats.{key}.std must be >= 0")
        out[key] = cut
    return out


# ----------------------------------------------------------------------------- tokenizer


def check_tokenizer(path: str, vocab_size: int, warn: Callable[[str], None]) -> None:
    """The file must be a SentencePiece model with a BOS piece whose ids fit the embedding."""
    if not os.path.isfile(path):
        raise CheckpointImportError(f"--tokenizer {path}: no such file")
    try:
        import sentencepiece  # Debian's python3-sentencepiece
    except ImportError:
        warn("python3-sentencepiece is not installed: the tokenizer file is copied unchecked")
        return
    processor = sentencepiece.SentencePieceProcessor()
    try:
        processor.Load(path)
    except (OSError, RuntimeError) as e:
        raise CheckpointImportError(f"--tokenizer {path}: not a SentencePiece model ({e})") from None
    if processor.bos_id() < 0:
        raise CheckpointImportError(f"--tokenizer {path}: the model has no BOS piece (π0.5 prompts start with BOS)")
    if processor.get_piece_size() > vocab_size:
        raise CheckpointImportError(
            f"--tokenizer {path}: {processor.get_piece_size()} pieces but the model embeds only {vocab_size} ids"
        )


# ----------------------------------------------------------------------------- import


class _Stages:
    def __init__(self, log: Callable[[str], None]):
        self.log = log
        self.start = time.perf_counter()

    def run(self, label: str, fn: Callable[[], Any]) -> Any:
        self.log(f"[import] {label} ...")
        t0 = time.perf_counter()
        result = fn()
        self.log(f"[import] {label}: {time.perf_counter() - t0:.2f}s")
        return result


def _checkpoint_paths(checkpoint: str) -> Tuple[str, str]:
    """(model.safetensors path, directory holding assets/)."""
    if os.path.isdir(checkpoint):
        path = os.path.join(checkpoint, CHECKPOINT_FILE)
        if not os.path.isfile(path):
            raise CheckpointImportError(f"no {CHECKPOINT_FILE} in checkpoint directory {checkpoint}")
        return path, checkpoint
    if os.path.isfile(checkpoint):
        return checkpoint, os.path.dirname(os.path.abspath(checkpoint))
    raise CheckpointImportError(f"checkpoint {checkpoint} does not exist")


@torch.no_grad()
def load_weights(policy: Pi05Policy, tensors: SafetensorsFile, plan: KeyPlan, strict: bool) -> None:
    """Copy every planned tensor into ``policy`` (as float32), then check the tied head."""
    params = dict(policy.named_parameters())
    for ours, src in plan.sources.items():
        params[ours].copy_(tensors.get(src).to(torch.float32))
    report = plan.report
    if report.lm_head == "tied":
        head = tensors.get(plan.lm_head_source).to(torch.float32)
        if not torch.equal(head, params[EMBED_KEY]):
            report.lm_head = "mismatch"
            message = f"{plan.lm_head_source} differs from the embedding; embed_tokens is used (the LM head is tied)"
            if strict:
                raise CheckpointImportError(f"--strict: {message}")
            report.warnings.append(message)


def import_checkpoint(
    checkpoint: str,
    asset_id: str,
    tokenizer: Optional[str],
    profile: str,
    out: str,
    config: Optional[str] = None,
    layout: str = "auto",
    norm: str = "quantile",
    dtype: str = "float32",
    strict: bool = False,
    name: Optional[str] = None,
    log: Optional[Callable[[str], None]] = None,
) -> Tuple[Dict[str, Any], KeyReport]:
    log = log or (lambda msg: print(msg, flush=True))
    stages = _Stages(log)
    if dtype not in DTYPES:
        raise CheckpointImportError(f"--dtype must be one of {DTYPES}, got {dtype!r}")
    if not tokenizer:
        raise CheckpointImportError(
            "--tokenizer is required: a real π0.5 checkpoint needs its SentencePiece model "
            "(PaliGemma's paligemma_tokenizer.model); the byte tokenizer only fits toy bundles"
        )
    if dtype != "float32" and "dtype" not in inspect.signature(write_bundle).parameters:
        raise CheckpointImportError("--dtype bfloat16 needs export.write_bundle(dtype=...), which is missing")
    robot = load_profile(profile)
    weights_path, checkpoint_dir = _checkpoint_paths(checkpoint)
    norm_path = os.path.join(checkpoint_dir, "assets", asset_id, NORM_STATS_FILE)

    tensors = stages.run(f"open {weights_path}", lambda: SafetensorsFile(weights_path))
    try:
        infos = {n: (tensors.info(n).shape, tensors.info(n).dtype) for n in tensors.names()}
        plan = stages.run("map and check keys", lambda: plan_keys(infos, layout=layout, config=config))
        report = plan.report
        log(report.format(with_warnings=False))
        errors = report.errors(strict)
        if errors:
            raise CheckpointImportError(
                f"{weights_path} cannot be imported{' (--strict)' if strict else ''}: " + "; ".join(errors)
            )
        cfg = apply_profile(plan.cfg, robot)
        normalization = load_norm_stats(norm_path, norm, cfg.real_action_dim, cfg.state_dim)
        check_tokenizer(tokenizer, cfg.lm.vocab_size, report.warnings.append)
        policy = stages.run(f"allocate {cfg.name} (float32)", lambda: Pi05Policy(cfg))
        stages.run(f"load {len(plan.sources)} tensors", lambda: load_weights(policy, tensors, plan, strict))
        for w in report.warnings:
            log(f"warning: {w}")
    finally:
        tensors.close()

    os.makedirs(out, exist_ok=True)
    stale = os.path.join(out, "manifest.json")
    if os.path.exists(stale):
        os.remove(stale)  # a manifest must never name a half-copied tokenizer
    tokenizer_copy = os.path.join(out, TOKENIZER_FILE)
    if os.path.abspath(tokenizer) != os.path.abspath(tokenizer_copy):
        shutil.copyfile(tokenizer, tokenizer_copy)
    fields = {
        "tokenizer": {"type": "sentencepiece", "path": TOKENIZER_FILE, "sha256": sha256_file(tokenizer_copy)},
        "camera_sources": {c["slot"]: c.get("source") for c in robot["cameras"]},
        "source": {
            "checkpoint": os.path.abspath(weights_path),
            "layout": report.layout,
            "asset_id": asset_id,
            "profile": robot["name"],
            "norm": norm,
        },
    }
    bundle_name = name or f"{cfg.display_name}-{robot['name']}"
    kwargs: Dict[str, Any] = {"name": bundle_name, "normalization": normalization, "log": log}
    if dtype != "float32":
        kwargs["dtype"] = dtype
    takes_fields = "manifest_fields" in inspect.signature(write_bundle).parameters
    if takes_fields:
        kwargs["manifest_fields"] = fields
    manifest = write_bundle(policy, 0, out, **kwargs)
    if not takes_fields:  # an older write_bundle: add the fields and rewrite atomically
        manifest.update(fields)
        write_manifest(out, manifest)
    log(f"[import] bundle {out} ({bundle_name}) in {time.perf_counter() - stages.start:.2f}s")
    return manifest, report


# ----------------------------------------------------------------------------- CLI


def _parse(argv: Optional[Sequence[str]]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m seam_export.import_checkpoint", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--checkpoint", required=True, help=f"directory with {CHECKPOINT_FILE} and assets/ (or the file itself)"
    )
    parser.add_argument("--asset-id", required=True, help="assets/<ID>/norm_stats.json, e.g. libero or droid")
    parser.add_argument("--tokenizer", help="PaliGemma SentencePiece model (paligemma_tokenizer.model); required")
    parser.add_argument("--profile", required=True, help="libero, droid, or a profile JSON path")
    parser.add_argument("--out", required=True, help="bundle directory (created if missing)")
    parser.add_argument("--config", choices=sorted(CONFIGS), help="model config; default: inferred from shapes")
    parser.add_argument("--layout", default="auto", choices=LAYOUTS)
    parser.add_argument("--norm", default="quantile", choices=NORM_MODES)
    parser.add_argument("--dtype", default="float32", choices=DTYPES)
    parser.add_argument("--strict", action="store_true", help="also fail on unexpected keys and an untied LM head")
    parser.add_argument("--name", help="manifest name (default <config display name>-<profile>)")
    return parser.parse_args(argv)


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parse(argv)
    torch.set_num_threads(1)
    try:
        import_checkpoint(
            args.checkpoint,
            args.asset_id,
            args.tokenizer,
            args.profile,
            args.out,
            config=args.config,
            layout=args.layout,
            norm=args.norm,
            dtype=args.dtype,
            strict=args.strict,
            name=args.name,
        )
    except ValueError as e:  # CheckpointImportError, SafetensorsError, bad config
        print(f"import_checkpoint: {e}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
