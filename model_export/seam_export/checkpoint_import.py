"""Import a real π0.5 checkpoint (openpi PyTorch or LeRobot safetensors) into a SEAM bundle.

Contract
- ``import_checkpoint(checkpoint, asset_id, tokenizer, profile, out, config=None,
  layout="auto", norm="quantile", dtype="float32", strict=False, name=None, log=None,
  norm_stats=None, state_input=None, horizon=None, execute_steps=None)`` reads
  ``<checkpoint>/model.safetensors`` (``checkpoint`` may also name the .safetensors file; the
  other files are then looked up beside it) with safetensors_io (one tensor at a time), maps
  its keys onto pi05.Pi05Policy's names, checks every shape against the config, loads the
  weights into a float32 policy shaped by the robot profile and the checkpoint's own
  config.json, and writes the bundle with export.write_bundle (``dtype`` "bfloat16" is
  passed on). The bundle holds ``tokenizer.model`` (a copy of ``tokenizer``); its manifest
  carries ``tokenizer`` {type sentencepiece, path, sha256}, the profile's
  ``camera_sources`` and ``source`` (where every value came from, see "Provenance").
  Returns ``(manifest, KeyReport)``. docs/checkpoints.md tables which upstream checkpoints
  import with which flags.
- Bad input raises ``CheckpointImportError`` (a ValueError) naming the file, field or flag;
  malformed safetensors raise safetensors_io.SafetensorsError (also a ValueError). The CLI
  prints the reason on stderr and exits 2; success exits 0. Progress stages with wall times,
  the key report and every warning go to stdout.
- The source is told from its files, never from key names (``detect_source``):
  ``config.json`` with ``"type": "pi05"`` or a ``policy_preprocessor.json`` is LeRobot
  (``"type"`` of another policy is an error); ``config.json`` with openpi's converter fields
  (``action_dim``, ``action_horizon``, ``paligemma_variant``, ``action_expert_variant``,
  ``precision``), or a ``metadata.pt`` beside the weights (openpi's PyTorch training save), is
  openpi; anything else is "unknown". LeRobot configs that change what the model sees or
  emits (``use_relative_actions``, ``use_visual_memory``, ``use_proprioceptive_memory``, an
  enabled ``relative_actions_processor``) are refused: the runtime cannot reproduce them.
- Key checks (``KeyReport``, also printed): ``missing`` (a parameter the model needs that
  the checkpoint lacks), ``unexpected`` (a checkpoint tensor the model has no place for),
  ``wrong_shape`` (name, shape in the file, shape the config needs), ``ignored`` (tensors
  known to be unused by π0.5 inference, see below), and the tied LM head. Missing or
  wrong-shape keys always fail (the model would be wrong); unexpected keys fail only with
  ``strict``, otherwise they are a warning. ``--layout auto`` follows the source (openpi or
  lerobot); for an unknown source it is detected from the key names.
- Tied LM head (``paligemma_with_expert.paligemma.lm_head.weight``): absent is fine; equal
  to ``embed_tokens`` is fine; present while ``embed_tokens`` is absent (what upstream's
  safetensors ``save_model`` writes: one name per shared tensor, and it keeps the head), it
  is used as ``embed_tokens``; present and different is an error with ``strict``, a warning
  otherwise (embed_tokens is used: the prefix never reads the head).
- Config: ``config`` by name, else inferred from the shapes of a few signature tensors
  (embedding, patch embedding, expert adaRMS dense, action projection, layer counts)
  against every registered config; the real π0.5 sizes give ``pi05``. No match is an error
  asking for ``--config``. config.json's ``action_dim`` (openpi) / ``max_action_dim``
  (LeRobot) must equal the model's action width; its variants must be ("gemma_2b",
  "gemma_300m") for ``pi05`` (a ``_lora`` variant is a warning: openpi's converter dropped
  LoRA adapters before its fix for openpi issue #958).
- State input (manifest ``state_input``): ``state_input`` ("prompt" -> ``discrete_in_prompt``,
  "none" -> ``none``) wins; a LeRobot π0.5 checkpoint always has the state in the prompt;
  an openpi checkpoint's config.json does not say which training config made it, so the
  profile's ``openpi_config`` names it and ``OPENPI_STATE_INPUT`` gives its state input
  (openpi ``training/config.py``: ``pi05_libero`` has ``discrete_state_input=False``);
  otherwise the import refuses and names ``--state-input``.
- Horizon H and K (manifest ``horizon``, ``default_execute_steps``): ``horizon`` /
  ``execute_steps`` win; else the checkpoint's config.json (openpi ``action_horizon``;
  LeRobot ``chunk_size`` and ``n_action_steps``) wins over the profile, and a profile that
  disagrees is a warning naming both values; else the profile. A K above H that came from a
  flag is an error; one that came from the profile or the checkpoint is cut to H with a
  warning. LeRobot's ``tokenizer_max_length`` and ``num_inference_steps`` set ``max_tokens``
  and ``default_num_steps``.
- Normalization stats, first found wins (``find_norm_stats``):
  1. ``norm_stats`` (``--norm-stats FILE``): an openpi ``norm_stats.json`` from anywhere;
  2. LeRobot: ``policy_preprocessor.json`` names the ``normalizer_processor`` step's
     ``state_file`` (``policy_preprocessor_step_<i>_normalizer_processor.safetensors``,
     flat keys ``observation.state.q01`` / ``.q99``), ``policy_postprocessor.json`` the
     ``unnormalizer_processor``'s (``action.q01`` / ``.q99``; the normalizer's copy is used
     only when there is no unnormalizer). Only QUANTILES (π0.5's norm_map for STATE and
     ACTION) is accepted. A normalizer without stats (``lerobot/pi05_base``) falls through;
  3. ``<dir>/assets/<asset_id>/norm_stats.json``; without ``asset_id`` the only
     norm_stats.json below ``assets/`` (several are an error listing them).
  None found is an error listing every place looked at, with the openpi converter's gap
  (it copies ``assets/`` from the checkpoint's parent folder, upstream issue #638) and the
  fix. openpi files (``{"norm_stats": {"state"|"actions": {"mean", "std", "q01", "q99"}}}``):
  ``norm`` "quantile" writes q01/q99, "mean_std" writes mean/std. Stats longer than the
  profile's dims are cut to them; shorter, non-finite, q99 < q01 or std < 0 is an error
  naming the field. LeRobot's stats must have exactly the profile's state_dim when the state
  is in the prompt (LeRobot writes every state dim into it).
- LeRobot's QUANTILES is not openpi's quantile formula: ``2·(x − q01)/d − 1`` with
  ``d = q99 − q01``, or the step's ``eps`` (1e-8) only where ``d = 0``, against openpi's
  ``(x − q01)/(q99 − q01 + 1e-6)·2 − 1``. LeRobot stats are therefore written as
  normalization mode ``lerobot_quantiles`` ({q01, q99, eps} per key, float32 values as
  LeRobot holds them), which the runtime computes with LeRobot's denominator
  (BUNDLE_FORMAT.md); openpi files give mode ``quantile`` (or ``mean_std``).
- Provenance (manifest ``source``): checkpoint, kind and evidence, layout, asset_id,
  profile, norm, ``stats`` {format, formula, state/actions: {file, keys}}, ``state_input``,
  ``horizon``, ``execute_steps``: each {value, from}.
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

(``…`` is ``paligemma_with_expert.paligemma``.) ``auto`` follows the source (LeRobot's
``lerobot/pi05_base`` holds bare openpi names: the "lerobot" rules accept them); for an
unknown source it picks "lerobot" when any key starts with ``model.`` or uses an older
transformers name above, else "openpi". Two checkpoint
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

import numpy as np  # noqa: E402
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
# Robot profiles whose openpi client observation keys seam-server knows (server/openpi).
OPENPI_CLIENT_LAYOUTS = ("libero", "droid", "aloha")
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

# Upstream files beside model.safetensors.
CONFIG_FILE = "config.json"
PREPROCESSOR_FILE = "policy_preprocessor.json"
POSTPROCESSOR_FILE = "policy_postprocessor.json"
OPENPI_TRAIN_METADATA = "metadata.pt"
OPENPI_CONFIG_FIELDS = ("action_dim", "action_horizon", "paligemma_variant", "action_expert_variant", "precision")
LEROBOT_TYPE = "pi05"
LEROBOT_STATE_KEY = "observation.state"  # LeRobot's OBS_STATE
LEROBOT_ACTION_KEY = "action"  # LeRobot's ACTION
LEROBOT_EPS = 1e-8  # _NormalizationMixin.eps, when the step's config does not say
# LeRobot config.json switches whose model or processors the runtime cannot reproduce.
LEROBOT_REFUSED = {
    "use_relative_actions": "actions are offsets from the state, added back by LeRobot's postprocessor",
    "use_visual_memory": "MEM feeds past frames into SigLIP",
    "use_proprioceptive_memory": "MEM feeds past states as continuous tokens and drops the state from the prompt",
}
# Variants a registered config must show in config.json ("_lora" stripped).
EXPECTED_VARIANTS = {"pi05": ("gemma_2b", "gemma_300m")}

# --state-input values -> the manifest's state_input.
STATE_INPUT_FLAGS = {"prompt": "discrete_in_prompt", "none": "none"}
# openpi training config -> state input (openpi training/config.py at 15a9616: Pi0Config's
# discrete_state_input, which defaults to pi05=True). Profiles name the config in
# "openpi_config"; docs/checkpoints.md repeats this table.
OPENPI_STATE_INPUT = {
    "pi05_libero": "none",  # Pi0Config(pi05=True, action_horizon=10, discrete_state_input=False)
    "pi05_droid": "prompt",  # Pi0Config(action_horizon=15, pi05=True)
    "pi05_base": "prompt",  # the pretrained base: π0.5's default
}
OPENPI_CONVERTER_GAP = (
    "openpi's examples/convert_jax_model_to_pytorch.py copies assets/ from the parent folder of "
    "--checkpoint_dir, not from the checkpoint itself (upstream issue #638), so a converted "
    "directory often has no assets/: copy the training checkpoint's assets/ folder (e.g. "
    "<checkpoint>/assets/physical-intelligence/libero/norm_stats.json for pi05_libero) into the "
    "converted directory, or pass --norm-stats FILE"
)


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
    # A "chunk" config reads the whole chunk as one token; π0.5 (per-step) reads one row.
    action_width = getattr(cfg, "action_token_width", cfg.action_dim)
    linear("action_in_proj.", action_width, ex.width, True)
    linear("action_out_proj.", ex.width, action_width, True)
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
    source: str = "unknown"  # openpi | lerobot | unknown (detect_source)
    notes: List[str] = field(default_factory=list)  # where the stats, state input, H and K came from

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
        lines += [f"import: {n}" for n in self.notes]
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
    looks_like = detect_layout(names)
    if (report.missing or report.unexpected) and looks_like != resolved:
        report.warnings.append(f"the key names look like the {looks_like} layout; try --layout {looks_like}")
    sources = {ours: src for ours, src in by_canonical.items() if ours in want}
    return KeyPlan(report, cfg, sources, lm_head_source)


# ----------------------------------------------------------------------------- profile


def load_profile(spec: str) -> Dict[str, Any]:
    """A robot profile by name (profiles/<name>.json) or path, checked.

    Fields: ``name``; ``cameras`` = [{"slot": one of config.CAMERAS, "source": robot
    camera name or null}] in slot order; ``real_action_dim``, ``state_dim``, ``horizon``,
    ``default_execute_steps`` (ints); ``dim_groups`` {name: [dims]}; optional
    ``openpi_config``: the openpi training config whose checkpoints the profile serves
    (a key of OPENPI_STATE_INPUT, e.g. "pi05_libero"), which says an openpi checkpoint's
    state input. Other fields (``description``, ``notes``) are documentation.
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
    openpi_config = profile.get("openpi_config")
    if openpi_config is not None and openpi_config not in OPENPI_STATE_INPUT:
        raise fail(f"'openpi_config' must be one of {sorted(OPENPI_STATE_INPUT)} or absent, got {openpi_config!r}")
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


# ----------------------------------------------------------------------------- the source


def _read_json(path: str) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except json.JSONDecodeError as e:
        raise CheckpointImportError(f"{path}: not valid JSON: {e}") from None
    except OSError as e:
        raise CheckpointImportError(f"{path}: cannot be read: {e}") from None


@dataclass
class SourceInfo:
    """What the checkpoint's own files say (``detect_source``); None where they say nothing."""

    kind: str  # "openpi" | "lerobot" | "unknown"
    evidence: str  # the file that told
    directory: str
    config: Dict[str, Any] = field(default_factory=dict)  # config.json, {} if none or not recognized
    horizon: Optional[int] = None  # openpi action_horizon / LeRobot chunk_size
    horizon_field: str = ""
    execute_steps: Optional[int] = None  # LeRobot n_action_steps
    action_dim: Optional[int] = None  # openpi action_dim / LeRobot max_action_dim
    action_dim_field: str = ""
    max_state_dim: Optional[int] = None  # LeRobot
    max_tokens: Optional[int] = None  # LeRobot tokenizer_max_length
    num_steps: Optional[int] = None  # LeRobot num_inference_steps
    variants: Tuple[Optional[str], Optional[str]] = (None, None)  # (paligemma, action expert)
    precision: Optional[str] = None  # openpi precision / LeRobot dtype
    warnings: List[str] = field(default_factory=list)

    @property
    def layout(self) -> Optional[str]:
        """The key layout this source writes (None: unknown, detect it from the keys)."""
        return self.kind if self.kind in ("openpi", "lerobot") else None


def _positive_int(config: Dict[str, Any], key: str, path: str) -> Optional[int]:
    value = config.get(key)
    if value is None:
        return None
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise CheckpointImportError(f"{path}: {key!r} must be a positive int, got {value!r}")
    return value


def _optional_str(config: Dict[str, Any], key: str, path: str) -> Optional[str]:
    value = config.get(key)
    if value is not None and not isinstance(value, str):
        raise CheckpointImportError(f"{path}: {key!r} must be a string, got {value!r}")
    return value


def _processor_steps(directory: str, filename: str) -> Optional[List[Dict[str, Any]]]:
    """The ``steps`` of a LeRobot processor pipeline file, or None without the file."""
    path = os.path.join(directory, filename)
    if not os.path.isfile(path):
        return None
    doc = _read_json(path)
    steps = doc.get("steps") if isinstance(doc, dict) else None
    if not isinstance(steps, list) or not all(isinstance(step, dict) for step in steps):
        raise CheckpointImportError(f"{path}: needs a 'steps' list of objects")
    return steps


def detect_source(directory: str) -> SourceInfo:
    """openpi, LeRobot or unknown, from the files beside model.safetensors (module contract)."""
    config_path = os.path.join(directory, CONFIG_FILE)
    config = _read_json(config_path) if os.path.isfile(config_path) else None
    if config is not None and not isinstance(config, dict):
        raise CheckpointImportError(f"{config_path}: must hold a JSON object")
    preprocessor = _processor_steps(directory, PREPROCESSOR_FILE)
    warnings: List[str] = []
    if config is not None and "type" in config:
        if config["type"] != LEROBOT_TYPE:
            raise CheckpointImportError(
                f"{config_path}: 'type' is {config['type']!r}; only LeRobot's π0.5 policy ({LEROBOT_TYPE!r}) imports"
            )
        info = SourceInfo("lerobot", f'{CONFIG_FILE} "type": "{LEROBOT_TYPE}"', directory, config)
    elif config is not None and any(k in config for k in OPENPI_CONFIG_FIELDS):
        if preprocessor is not None:
            raise CheckpointImportError(
                f"{directory}: {CONFIG_FILE} holds openpi's converter fields but {PREPROCESSOR_FILE} is LeRobot's; "
                "remove the file that does not belong"
            )
        info = SourceInfo("openpi", f"{CONFIG_FILE} with openpi's converter fields", directory, config)
    else:
        if config is not None:
            warnings.append(f"{config_path} is neither openpi's converter config nor LeRobot's; it is not read")
        if preprocessor is not None:
            info = SourceInfo("lerobot", PREPROCESSOR_FILE, directory)
        elif os.path.isfile(os.path.join(directory, OPENPI_TRAIN_METADATA)):
            info = SourceInfo("openpi", f"{OPENPI_TRAIN_METADATA} (openpi's PyTorch training checkpoint)", directory)
        else:
            info = SourceInfo(
                "unknown", f"no {CONFIG_FILE}, {PREPROCESSOR_FILE} or {OPENPI_TRAIN_METADATA}", directory
            )
    info.warnings = warnings
    c, where = info.config, config_path
    if info.kind == "openpi" and c:
        info.horizon, info.horizon_field = _positive_int(c, "action_horizon", where), "action_horizon"
        info.action_dim, info.action_dim_field = _positive_int(c, "action_dim", where), "action_dim"
        info.variants = (_optional_str(c, "paligemma_variant", where), _optional_str(c, "action_expert_variant", where))
        info.precision = _optional_str(c, "precision", where)
    elif info.kind == "lerobot":
        for key, why in LEROBOT_REFUSED.items():
            if c.get(key):
                raise CheckpointImportError(f"{where}: {key!r} is true ({why}); the SEAM runtime cannot serve that")
        info.horizon, info.horizon_field = _positive_int(c, "chunk_size", where), "chunk_size"
        info.execute_steps = _positive_int(c, "n_action_steps", where)
        if info.horizon is not None and info.execute_steps is not None and info.execute_steps > info.horizon:
            raise CheckpointImportError(
                f"{where}: 'n_action_steps' {info.execute_steps} exceeds 'chunk_size' {info.horizon}"
            )
        info.action_dim, info.action_dim_field = _positive_int(c, "max_action_dim", where), "max_action_dim"
        info.max_state_dim = _positive_int(c, "max_state_dim", where)
        info.max_tokens = _positive_int(c, "tokenizer_max_length", where)
        info.num_steps = _positive_int(c, "num_inference_steps", where)
        info.variants = (_optional_str(c, "paligemma_variant", where), _optional_str(c, "action_expert_variant", where))
        info.precision = None if c.get("dtype") is None else str(c["dtype"])
        for i, step in enumerate(preprocessor or []):
            name = step.get("registry_name")
            if name == "relative_actions_processor" and (step.get("config") or {}).get("enabled"):
                raise CheckpointImportError(
                    f"{os.path.join(directory, PREPROCESSOR_FILE)}: step {i} (relative_actions_processor) is enabled: "
                    f"{LEROBOT_REFUSED['use_relative_actions']}; the SEAM runtime cannot serve that"
                )
        names = [step.get("registry_name") for step in preprocessor or []]
        if preprocessor is not None and "pi05_prepare_state_tokenizer_processor_step" not in names:
            info.warnings.append(
                f"{PREPROCESSOR_FILE} has no pi05_prepare_state_tokenizer_processor_step (steps: {names}); "
                "is this a π0.5 preprocessor?"
            )
    return info


def check_source_config(
    source: SourceInfo, cfg: ModelConfig, profile: Dict[str, Any], warn: Callable[[str], None]
) -> None:
    """config.json against the weights' config and the profile (module contract)."""
    where = os.path.join(source.directory, CONFIG_FILE)
    if source.action_dim is not None and source.action_dim != cfg.action_dim:
        raise CheckpointImportError(
            f"{where}: {source.action_dim_field!r} is {source.action_dim} but the weights' config {cfg.name!r} "
            f"has action_dim {cfg.action_dim}"
        )
    if source.max_state_dim is not None and profile["state_dim"] > source.max_state_dim:
        raise CheckpointImportError(
            f"profile {profile['name']!r}: state_dim {profile['state_dim']} exceeds {where} 'max_state_dim' "
            f"{source.max_state_dim}"
        )
    base = []
    for key, value in zip(("paligemma_variant", "action_expert_variant"), source.variants):
        if value is not None and value.endswith("_lora"):
            warn(
                f"{where}: {key} {value!r}: openpi's converter dropped LoRA adapters before its merge fix "
                "(openpi issue #958); make sure these weights were converted with the merge"
            )
            value = value[: -len("_lora")]
        base.append(value)
    want = EXPECTED_VARIANTS.get(cfg.name)
    if want is not None and any(got is not None and got != need for got, need in zip(base, want)):
        raise CheckpointImportError(
            f"{where}: variants {list(source.variants)} do not fit config {cfg.name!r} (needs {list(want)})"
        )


# ----------------------------------------------------------------------------- state input, H, K


def resolve_state_input(flag: Optional[str], source: SourceInfo, profile: Dict[str, Any]) -> Tuple[str, str]:
    """(manifest state_input, where it came from); refuses rather than guessing."""
    if flag is not None:
        if flag not in STATE_INPUT_FLAGS:
            raise CheckpointImportError(f"--state-input must be one of {sorted(STATE_INPUT_FLAGS)}, got {flag!r}")
        return STATE_INPUT_FLAGS[flag], f"--state-input {flag}"
    if source.kind == "lerobot":
        return STATE_INPUT_FLAGS["prompt"], "LeRobot π0.5 (its preprocessor always writes the state into the prompt)"
    choices = "pass --state-input prompt (openpi's pi05_droid, pi05_base) or --state-input none (pi05_libero)"
    if source.kind == "openpi":
        trained = profile.get("openpi_config")
        if trained is None:
            raise CheckpointImportError(
                f"cannot tell the state input: openpi's {CONFIG_FILE} does not name the training config, and profile "
                f"{profile['name']!r} has no 'openpi_config' (one of {sorted(OPENPI_STATE_INPUT)}); {choices}"
            )
        flag = OPENPI_STATE_INPUT[trained]
        return STATE_INPUT_FLAGS[flag], f"profile {profile['name']}: openpi config {trained} (state input {flag})"
    raise CheckpointImportError(
        f"cannot tell the state input: {source.directory} is neither openpi's nor LeRobot's "
        f"({source.evidence}); {choices}"
    )


def resolve_chunking(
    source: SourceInfo, profile: Dict[str, Any], horizon: Optional[int], execute_steps: Optional[int]
) -> Tuple[int, int, str, str, List[str]]:
    """(H, K, where H came from, where K came from, warnings): flags, then config.json, then the profile."""
    for flag, value in (("--horizon", horizon), ("--execute-steps", execute_steps)):
        if value is not None and (not isinstance(value, int) or isinstance(value, bool) or value < 1):
            raise CheckpointImportError(f"{flag} must be a positive int, got {value!r}")
    name, warnings = profile["name"], []
    if horizon is not None:
        H, from_h = horizon, "--horizon"
    elif source.horizon is not None:
        H, from_h = source.horizon, f"{CONFIG_FILE} {source.horizon_field}"
        if profile["horizon"] != H:
            warnings.append(
                f"profile {name!r} has horizon {profile['horizon']} but the checkpoint's {CONFIG_FILE} has "
                f"{source.horizon_field} {H}: using {H} (--horizon chooses)"
            )
    else:
        H, from_h = profile["horizon"], f"profile {name}"
    if execute_steps is not None:
        if execute_steps > H:
            raise CheckpointImportError(f"--execute-steps {execute_steps} exceeds the horizon {H} ({from_h})")
        return H, execute_steps, from_h, "--execute-steps", warnings
    if source.execute_steps is not None:
        K, from_k = source.execute_steps, f"{CONFIG_FILE} n_action_steps"
        if profile["default_execute_steps"] != K:
            warnings.append(
                f"profile {name!r} has default_execute_steps {profile['default_execute_steps']} but the checkpoint's "
                f"{CONFIG_FILE} has n_action_steps {K}: using {K} (--execute-steps chooses)"
            )
    else:
        K, from_k = profile["default_execute_steps"], f"profile {name}"
    if K > H:
        warnings.append(f"K = {K} ({from_k}) exceeds the horizon {H} ({from_h}): using K = {H}")
        K, from_k = H, f"{from_k}, cut to the horizon"
    return H, K, from_h, from_k, warnings


# ----------------------------------------------------------------------------- norm stats


@dataclass
class NormStats:
    """The manifest's ``normalization`` object, where it came from, and what to warn about."""

    normalization: Dict[str, Any]
    provenance: Dict[str, Any]
    warnings: List[str] = field(default_factory=list)


def load_norm_stats(path: str, mode: str, action_dims: int, state_dims: int) -> Dict[str, Any]:
    """The manifest's ``normalization`` object from an openpi norm_stats.json."""
    if mode not in NORM_MODES:
        raise CheckpointImportError(f"--norm must be one of {NORM_MODES}, got {mode!r}")
    if not os.path.isfile(path):
        raise CheckpointImportError(f"no norm stats at {path}")
    doc = _read_json(path)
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


def _openpi_stats(path: str, mode: str, action_dims: int, state_dims: int) -> NormStats:
    fields = ("q01", "q99") if mode == "quantile" else ("mean", "std")
    provenance = {"format": "openpi norm_stats.json", "formula": f"openpi {mode}"}
    for key in ("state", "actions"):
        provenance[key] = {"file": os.path.abspath(path), "keys": [f"norm_stats.{key}.{f}" for f in fields]}
    return NormStats(load_norm_stats(path, mode, action_dims, state_dims), provenance)


def find_asset_norm_stats(directory: str, asset_id: Optional[str]) -> Tuple[Optional[str], Optional[str], List[str]]:
    """(norm_stats.json path or None, its asset id, where it looked) below ``<directory>/assets``.

    Without ``asset_id`` the only norm_stats.json anywhere below assets/ is taken (openpi's
    asset id defaults to the dataset's repo id, e.g. physical-intelligence/libero); several
    are an error listing them.
    """
    assets = os.path.join(directory, "assets")
    if asset_id:
        path = os.path.join(assets, asset_id, NORM_STATS_FILE)
        return (path if os.path.isfile(path) else None), asset_id, [path]
    found = []
    for root, dirs, files in os.walk(assets):
        dirs.sort()
        if NORM_STATS_FILE in files:
            found.append(os.path.join(root, NORM_STATS_FILE))
    ids = [os.path.relpath(os.path.dirname(p), assets).replace(os.sep, "/") for p in found]
    if len(found) > 1:
        raise CheckpointImportError(
            f"{assets} holds {len(found)} {NORM_STATS_FILE} (asset ids {ids}); pass --asset-id with one of them"
        )
    if found:
        return found[0], ids[0], found
    return None, None, [os.path.join(assets, "<asset id>", NORM_STATS_FILE)]


def _asset_ids(directory: str) -> List[str]:
    assets = os.path.join(directory, "assets")
    ids = []
    for root, dirs, files in os.walk(assets):
        dirs.sort()
        if NORM_STATS_FILE in files:
            ids.append(os.path.relpath(root, assets).replace(os.sep, "/"))
    return ids


def _lerobot_step(steps: Optional[List[Dict[str, Any]]], registry_name: str) -> Optional[Tuple[int, Dict[str, Any]]]:
    for i, step in enumerate(steps or []):
        if step.get("registry_name") == registry_name:
            return i, step
    return None


def _lerobot_step_stats(
    directory: str, filename: str, found: Tuple[int, Dict[str, Any]], looked: List[str]
) -> Optional[Tuple[str, Dict[str, torch.Tensor], Dict[str, Any]]]:
    """(state_file path, its observation.state.* / action.* tensors, step config), or None without stats."""
    index, step = found
    registry = step.get("registry_name")
    config = step.get("config") or {}
    state_file = step.get("state_file")
    if state_file is None:
        looked.append(f"{os.path.join(directory, filename)} step {index} ({registry}): no state_file (no stats)")
        return None
    if not isinstance(state_file, str) or os.path.basename(state_file) != state_file:
        raise CheckpointImportError(f"{os.path.join(directory, filename)} step {index}: bad state_file {state_file!r}")
    path = os.path.join(directory, state_file)
    if not os.path.isfile(path):
        raise CheckpointImportError(
            f"{os.path.join(directory, filename)} step {index} ({registry}) names {state_file}, "
            f"but {path} does not exist"
        )
    with SafetensorsFile(path) as f:
        prefixes = (LEROBOT_STATE_KEY + ".", LEROBOT_ACTION_KEY + ".")
        tensors = {n: f.get(n) for n in f.names() if n.startswith(prefixes)}
    if not tensors:
        looked.append(f"{path}: no {LEROBOT_STATE_KEY}.* or {LEROBOT_ACTION_KEY}.* stats")
        return None
    return path, tensors, config


def _lerobot_quantiles(path: str, tensors: Dict[str, torch.Tensor], key: str) -> Tuple[np.ndarray, np.ndarray]:
    out = []
    for stat in ("q01", "q99"):
        name = f"{key}.{stat}"
        if name not in tensors:
            have = sorted(n for n in tensors if n.startswith(key + "."))
            raise CheckpointImportError(f"{path}: no tensor {name} (QUANTILES needs q01 and q99; has {have})")
        t = tensors[name]
        if t.dim() != 1 or not t.is_floating_point():
            raise CheckpointImportError(f"{path}: {name} must be a 1-D float tensor, got {t.dtype} {list(t.shape)}")
        values = t.to(torch.float32).numpy()  # LeRobot loads its stats as float32
        if not np.all(np.isfinite(values)):
            raise CheckpointImportError(f"{path}: {name} must be finite")
        out.append(values)
    q01, q99 = out
    if q01.shape != q99.shape:
        raise CheckpointImportError(f"{path}: {key}.q01 has {q01.size} dims but {key}.q99 has {q99.size}")
    bad = [i for i in range(q01.size) if q99[i] < q01[i]]
    if bad:
        raise CheckpointImportError(f"{path}: {key}.q99 < {key}.q01 in dims {bad}")
    return q01, q99


def _norm_mode_of(config: Dict[str, Any], feature_type: str, where: str, warnings: List[str]) -> None:
    norm_map = config.get("norm_map")
    mode = norm_map.get(feature_type) if isinstance(norm_map, dict) else None
    if mode is None:
        warnings.append(f"{where}: no norm_map.{feature_type}; taken as QUANTILES (π0.5's)")
    elif mode != "QUANTILES":
        raise CheckpointImportError(
            f"{where}: norm_map.{feature_type} is {mode!r}; only QUANTILES (π0.5's) imports from LeRobot's "
            "processors (--norm-stats FILE takes openpi-format stats instead)"
        )


def read_lerobot_stats(
    directory: str, action_dims: int, state_dims: int, exact_state: bool
) -> Tuple[Optional[NormStats], List[str]]:
    """The stats in LeRobot's normalizer / unnormalizer files, or (None, where it looked)."""
    looked: List[str] = []
    pre = _processor_steps(directory, PREPROCESSOR_FILE)
    post = _processor_steps(directory, POSTPROCESSOR_FILE)
    sources = {}
    for filename, steps, registry in (
        (PREPROCESSOR_FILE, pre, "normalizer_processor"),
        (POSTPROCESSOR_FILE, post, "unnormalizer_processor"),
    ):
        if steps is None:
            looked.append(f"{os.path.join(directory, filename)} (absent)")
            continue
        found = _lerobot_step(steps, registry)
        if found is None:
            looked.append(f"{os.path.join(directory, filename)}: no {registry} step")
            continue
        stats = _lerobot_step_stats(directory, filename, found, looked)
        if stats is not None:
            sources[registry] = stats
    if not sources:
        return None, looked
    warnings: List[str] = []
    normalizer = sources.get("normalizer_processor")
    if normalizer is None or not any(n.startswith(LEROBOT_STATE_KEY + ".") for n in normalizer[1]):
        raise CheckpointImportError(
            f"{os.path.join(directory, PREPROCESSOR_FILE)}: the normalizer_processor holds no "
            f"{LEROBOT_STATE_KEY} stats "
            "(pass --norm-stats FILE)"
        )
    state_path, state_tensors, state_config = normalizer
    _norm_mode_of(state_config, "STATE", state_path, warnings)
    state_q01, state_q99 = _lerobot_quantiles(state_path, state_tensors, LEROBOT_STATE_KEY)
    unnormalizer = sources.get("unnormalizer_processor")
    if unnormalizer is not None and f"{LEROBOT_ACTION_KEY}.q01" in unnormalizer[1]:
        action_path, action_tensors, action_config = unnormalizer
    else:
        action_path, action_tensors, action_config = normalizer
        warnings.append(f"no unnormalizer_processor action stats: the action stats come from {state_path}")
    _norm_mode_of(action_config, "ACTION", action_path, warnings)
    action_q01, action_q99 = _lerobot_quantiles(action_path, action_tensors, LEROBOT_ACTION_KEY)
    if action_path != state_path and f"{LEROBOT_ACTION_KEY}.q01" in state_tensors:
        other = _lerobot_quantiles(state_path, state_tensors, LEROBOT_ACTION_KEY)
        if not (np.array_equal(other[0], action_q01) and np.array_equal(other[1], action_q99)):
            warnings.append(
                f"the action stats of {state_path} differ from {action_path}'s; the unnormalizer's are used"
            )
    if exact_state and state_q01.size != state_dims:
        raise CheckpointImportError(
            f"{state_path}: {LEROBOT_STATE_KEY}.q01 has {state_q01.size} dims but the profile's state_dim is "
            f"{state_dims}; LeRobot writes every state dim into the prompt, so they must be equal"
        )
    if state_q01.size < state_dims:
        raise CheckpointImportError(
            f"{state_path}: {LEROBOT_STATE_KEY}.q01 has {state_q01.size} dims but the profile needs {state_dims}"
        )
    if action_q01.size < action_dims:
        raise CheckpointImportError(
            f"{action_path}: {LEROBOT_ACTION_KEY}.q01 has {action_q01.size} dims but the profile needs {action_dims}"
        )
    normalization: Dict[str, Any] = {"mode": "lerobot_quantiles"}
    provenance: Dict[str, Any] = {"format": "lerobot processors", "formula": "lerobot QUANTILES"}
    for key, path, config, q01, q99, dims, feature in (
        ("state", state_path, state_config, state_q01, state_q99, state_dims, LEROBOT_STATE_KEY),
        ("actions", action_path, action_config, action_q01, action_q99, action_dims, LEROBOT_ACTION_KEY),
    ):
        eps = config.get("eps", LEROBOT_EPS)
        if not isinstance(eps, (int, float)) or isinstance(eps, bool) or not (math.isfinite(eps) and eps > 0):
            raise CheckpointImportError(f"{path}: the step's eps must be a positive number, got {eps!r}")
        # float32 values, as LeRobot holds them (JSON writes each as the exact double).
        normalization[key] = {
            "q01": [float(v) for v in q01[:dims]],
            "q99": [float(v) for v in q99[:dims]],
            "eps": float(eps),
        }
        provenance[key] = {"file": path, "keys": [f"{feature}.q01", f"{feature}.q99"], "eps": float(eps)}
    if action_q01.size > action_dims:
        warnings.append(
            f"{action_path}: {action_q01.size} action dims, the profile serves the first {action_dims}"
        )
    return NormStats(normalization, provenance, warnings), looked


def find_norm_stats(
    directory: str,
    source: SourceInfo,
    asset_id: Optional[str],
    norm_stats: Optional[str],
    mode: str,
    action_dims: int,
    state_dims: int,
    exact_state: bool,
) -> Tuple[NormStats, Optional[str]]:
    """(stats, asset id used) in the order of the module contract; none found is an error listing where it looked."""
    if mode not in NORM_MODES:
        raise CheckpointImportError(f"--norm must be one of {NORM_MODES}, got {mode!r}")
    if norm_stats:
        if not os.path.isfile(norm_stats):
            raise CheckpointImportError(f"--norm-stats {norm_stats}: no such file")
        return _openpi_stats(norm_stats, mode, action_dims, state_dims), None
    looked: List[str] = []
    if source.kind == "lerobot":
        found, looked = read_lerobot_stats(directory, action_dims, state_dims, exact_state)
        if found is not None:
            if mode != "quantile":
                raise CheckpointImportError(
                    f"--norm {mode} applies to an openpi norm_stats.json; LeRobot's processors say QUANTILES"
                )
            return found, None
    path, used_id, asset_looked = find_asset_norm_stats(directory, asset_id)
    if path is not None:
        return _openpi_stats(path, mode, action_dims, state_dims), used_id
    looked += asset_looked
    message = f"no normalization stats for {directory}; looked at: " + "; ".join(looked)
    if asset_id:
        message += f" (asset ids under {os.path.join(directory, 'assets')}: {_asset_ids(directory)})"
    if source.kind == "lerobot":
        message += (
            ". LeRobot keeps the stats in its processors, and lerobot/pi05_base ships a normalizer without "
            "any: pass --norm-stats FILE (an openpi norm_stats.json)"
        )
    else:
        message += ". " + OPENPI_CONVERTER_GAP
    raise CheckpointImportError(message)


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
    asset_id: Optional[str],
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
    norm_stats: Optional[str] = None,
    state_input: Optional[str] = None,
    horizon: Optional[int] = None,
    execute_steps: Optional[int] = None,
) -> Tuple[Dict[str, Any], KeyReport]:
    log = log or (lambda msg: print(msg, flush=True))
    stages = _Stages(log)
    if dtype not in DTYPES:
        raise CheckpointImportError(f"--dtype must be one of {DTYPES}, got {dtype!r}")
    if norm not in NORM_MODES:
        raise CheckpointImportError(f"--norm must be one of {NORM_MODES}, got {norm!r}")
    if layout not in LAYOUTS:
        raise CheckpointImportError(f"--layout must be one of {LAYOUTS}, got {layout!r}")
    if not tokenizer:
        raise CheckpointImportError(
            "--tokenizer is required: a real π0.5 checkpoint needs its SentencePiece model "
            "(PaliGemma's paligemma_tokenizer.model); the byte tokenizer only fits toy bundles"
        )
    if dtype != "float32" and "dtype" not in inspect.signature(write_bundle).parameters:
        raise CheckpointImportError("--dtype bfloat16 needs export.write_bundle(dtype=...), which is missing")
    robot = load_profile(profile)
    weights_path, checkpoint_dir = _checkpoint_paths(checkpoint)
    source = detect_source(checkpoint_dir)

    tensors = stages.run(f"open {weights_path}", lambda: SafetensorsFile(weights_path))
    try:
        infos = {n: (tensors.info(n).shape, tensors.info(n).dtype) for n in tensors.names()}
        key_layout = layout if layout != "auto" else (source.layout or "auto")
        plan = stages.run("map and check keys", lambda: plan_keys(infos, layout=key_layout, config=config))
        report = plan.report
        report.source = source.kind
        report.notes.append(f"source {source.kind} ({source.evidence})")
        report.warnings.extend(source.warnings)
        log(report.format(with_warnings=False))
        errors = report.errors(strict)
        if errors:
            hints = [w for w in report.warnings if w.startswith("the key names look like")]
            raise CheckpointImportError(
                f"{weights_path} cannot be imported{' (--strict)' if strict else ''}: "
                + "; ".join(errors + hints)
            )
        check_source_config(source, plan.cfg, robot, report.warnings.append)
        state_value, state_from = resolve_state_input(state_input, source, robot)
        H, K, from_h, from_k, chunk_warnings = resolve_chunking(source, robot, horizon, execute_steps)
        report.warnings.extend(chunk_warnings)
        cfg = apply_profile(plan.cfg, robot)
        if getattr(cfg, "action_tokens", "per_step") != "per_step" and H != plan.cfg.horizon:
            raise CheckpointImportError(
                f"config {cfg.name!r} reads the whole chunk as one token, so its horizon must stay {plan.cfg.horizon} "
                f"(got {H} from {from_h})"
            )
        changes: Dict[str, Any] = {"horizon": H, "default_execute_steps": K, "state_input": state_value}
        if source.max_tokens is not None and source.max_tokens != cfg.max_tokens:
            changes["max_tokens"] = source.max_tokens
            report.notes.append(
                f"max_tokens {source.max_tokens} from {CONFIG_FILE} tokenizer_max_length "
                f"(config {cfg.name}: {cfg.max_tokens})"
            )
        if source.num_steps is not None:
            changes["default_num_steps"] = source.num_steps
            report.notes.append(f"default_num_steps {source.num_steps} from {CONFIG_FILE} num_inference_steps")
        cfg = dataclasses.replace(cfg, **changes)
        cfg.validate()
        stats, used_asset = find_norm_stats(
            checkpoint_dir, source, asset_id, norm_stats, norm, cfg.real_action_dim, cfg.state_dim,
            exact_state=state_value != "none",
        )
        report.warnings.extend(stats.warnings)
        report.notes.append(f"state input {state_value} ({state_from})")
        report.notes.append(f"horizon H {H} ({from_h}); K {K} ({from_k})")
        for key in ("state", "actions"):
            entry = stats.provenance[key]
            keys = ", ".join(entry["keys"])
            report.notes.append(f"{key} stats: {entry['file']} [{keys}] ({stats.provenance['formula']})")
        check_tokenizer(tokenizer, cfg.lm.vocab_size, report.warnings.append)
        for note in report.notes[1:]:
            log(f"import: {note}")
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
            "kind": source.kind,
            "evidence": source.evidence,
            "layout": report.layout,
            "asset_id": used_asset,
            "profile": robot["name"],
            "norm": stats.normalization["mode"],
            "stats": stats.provenance,
            "state_input": {"value": state_value, "from": state_from},
            "horizon": {"value": H, "from": from_h},
            "execute_steps": {"value": K, "from": from_k},
        },
    }
    if robot["name"] in OPENPI_CLIENT_LAYOUTS:
        # The key layout seam-server's openpi endpoint accepts from this robot's clients.
        fields["robot_profile"] = robot["name"]
    bundle_name = name or f"{cfg.display_name}-{robot['name']}"
    kwargs: Dict[str, Any] = {"name": bundle_name, "normalization": stats.normalization, "log": log}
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
        prog="python -m seam_export.import_checkpoint",
        description=__doc__.splitlines()[0] + " See docs/checkpoints.md.",
    )
    parser.add_argument(
        "--checkpoint", required=True,
        help=f"directory with {CHECKPOINT_FILE} (and config.json, LeRobot's processor files or assets/), "
        "or the .safetensors file itself",
    )
    parser.add_argument(
        "--asset-id",
        help="use assets/<ID>/norm_stats.json; default: the only norm_stats.json below assets/ "
        "(openpi's pi05_libero: physical-intelligence/libero, pi05_droid: droid)",
    )
    parser.add_argument(
        "--norm-stats", metavar="FILE", help="an openpi norm_stats.json from anywhere (wins over the rest)"
    )
    parser.add_argument("--tokenizer", help="PaliGemma SentencePiece model (paligemma_tokenizer.model); required")
    parser.add_argument("--profile", required=True, help="libero, droid, or a profile JSON path")
    parser.add_argument("--out", required=True, help="bundle directory (created if missing)")
    parser.add_argument(
        "--state-input", choices=sorted(STATE_INPUT_FLAGS),
        help="prompt: the discretized state is in the prompt (LeRobot, openpi pi05_droid/pi05_base); none: it is "
        "not (openpi pi05_libero). Default: from the source, or for openpi from the profile's openpi_config",
    )
    parser.add_argument(
        "--horizon", type=int, help="H; default: config.json (action_horizon / chunk_size), else the profile"
    )
    parser.add_argument("--execute-steps", type=int, help="K; default: config.json n_action_steps, else the profile")
    parser.add_argument("--config", choices=sorted(CONFIGS), help="model config; default: inferred from shapes")
    parser.add_argument("--layout", default="auto", choices=LAYOUTS, help="key names; auto: from the source")
    parser.add_argument("--norm", default="quantile", choices=NORM_MODES, help="which stats of a norm_stats.json")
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
            norm_stats=args.norm_stats,
            state_input=args.state_input,
            horizon=args.horizon,
            execute_steps=args.execute_steps,
        )
    except ValueError as e:  # CheckpointImportError, SafetensorsError, bad config
        print(f"import_checkpoint: {e}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
