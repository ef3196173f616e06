"""manifest.json construction, checksums, and a reader-side check.

Contract (BUNDLE_FORMAT.md, "manifest.json")
- ``build_manifest(cfg, seed, param_count, files, name=None, normalization=None,
  example_prompts=None)`` returns a dict holding every field of format version 1, and
  ``example_prompts`` (the task prompts a trained policy knows; clients default to the
  first) when given a non-empty list. ``files`` is {"prefix": entry or None, "expert": entry} with
  entry = {"path": relative file name, "sha256": lowercase hex}. ``normalization`` is the
  manifest's ``normalization`` object; without it (random init has no data statistics) the
  stats are the identity-ish quantiles q01 = −1, q99 = +1. A trained policy passes the
  quantiles of its demonstrations (demos.NormStats.manifest_entry()).
- ``file_entry(bundle_dir, filename)`` hashes a written file.
- ``write_manifest(bundle_dir, manifest)`` writes ``manifest.json`` (JSON, indent 2)
  atomically via a temporary file + rename; ``load_manifest(bundle_dir)`` reads it back.
- ``validate_manifest(manifest, bundle_dir)`` raises ValueError naming the first missing or
  bad field (normalization stats included: lengths, finite, q99 ≥ q01 for ``quantile``,
  std ≥ 0 for ``mean_std``; the optional ``tokenizer``: type, path, sha256; the optional
  ``example_prompts``: non-blank strings that, under the byte tokenizer, fit max_tokens with
  the widest state), or a checksum
  mismatch (module files, and a SentencePiece tokenizer file whose entry has a sha256);
  used by the tests and the parity fixture.
- Normalization modes: ``quantile`` (``{"q01", "q99"}`` per key), ``lerobot_quantiles``
  (``{"q01", "q99"}`` and an optional ``eps`` > 0 per key: LeRobot's QUANTILES, written by
  checkpoint_import for LeRobot checkpoints) and ``mean_std`` (``{"mean", "std"}`` per key,
  written by checkpoint_import for ``--norm mean_std``).
"""

import hashlib
import json
import math
import os
from typing import Any, Dict, Optional, Sequence

from . import FORMAT_VERSION
from .config import ModelConfig
from .prompt import longest_prompt_tokens

MANIFEST_NAME = "manifest.json"
# normalization.mode -> the per-key stats it needs
NORMALIZATION_STATS = {
    "quantile": ("q01", "q99"),
    "lerobot_quantiles": ("q01", "q99"),
    "mean_std": ("mean", "std"),
}
TOKENIZER_TYPES = ("byte", "sentencepiece")
REQUIRED_FIELDS = (
    "format_version",
    "name",
    "config",
    "seed",
    "dtype",
    "param_count",
    "horizon",
    "action_dim",
    "real_action_dim",
    "default_num_steps",
    "default_execute_steps",
    "dim_groups",
    "cameras",
    "image_size",
    "max_tokens",
    "state_dim",
    "state_input",
    "num_layers",
    "num_kv_heads",
    "head_dim",
    "prefix_len",
    "files",
    "normalization",
)


def sha256_file(path: str, chunk: int = 1 << 22) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        while True:
            block = f.read(chunk)
            if not block:
                break
            digest.update(block)
    return digest.hexdigest()


def file_entry(bundle_dir: str, filename: str) -> Dict[str, str]:
    return {"path": filename, "sha256": sha256_file(os.path.join(bundle_dir, filename))}


def _identity_quantiles(n: int) -> Dict[str, Any]:
    return {"q01": [-1.0] * n, "q99": [1.0] * n}


def build_manifest(
    cfg: ModelConfig,
    seed: int,
    param_count: Dict[str, int],
    files: Dict[str, Optional[Dict[str, str]]],
    name: Optional[str] = None,
    normalization: Optional[Dict[str, Any]] = None,
    dtype: str = "float32",
    example_prompts: Optional[Sequence[str]] = None,
) -> Dict[str, Any]:
    if normalization is None:
        normalization = {
            "mode": "quantile",
            "state": _identity_quantiles(cfg.state_dim),
            "actions": _identity_quantiles(cfg.real_action_dim),
        }
    manifest = {
        "format_version": FORMAT_VERSION,
        "name": name or cfg.display_name,
        "config": cfg.name,
        "seed": int(seed),
        "dtype": dtype,
        "param_count": {"prefix": int(param_count["prefix"]), "expert": int(param_count["expert"])},
        "horizon": cfg.horizon,
        "action_dim": cfg.action_dim,
        "real_action_dim": cfg.real_action_dim,
        "default_num_steps": cfg.default_num_steps,
        "default_execute_steps": cfg.default_execute_steps,
        "dim_groups": {k: list(v) for k, v in cfg.dim_groups.items()},
        "cameras": list(cfg.cameras),
        "image_size": cfg.vision.image_size,
        "max_tokens": cfg.max_tokens,
        "state_dim": cfg.state_dim,
        "state_input": cfg.state_input,
        "num_layers": cfg.num_layers,
        "num_kv_heads": cfg.lm.num_kv_heads,
        "head_dim": cfg.head_dim,
        "prefix_len": cfg.prefix_len,
        "files": {"prefix": files.get("prefix"), "expert": files["expert"]},
        # Random-init and toy bundles use the byte tokenizer (id = 3 + UTF-8 byte, BOS 1,
        # pad 0); imported checkpoints name their SentencePiece model here.
        "tokenizer": {"type": "byte"},
        "normalization": normalization,
    }
    if example_prompts:
        manifest["example_prompts"] = [str(p) for p in example_prompts]
    return manifest


def write_manifest(bundle_dir: str, manifest: Dict[str, Any]) -> str:
    path = os.path.join(bundle_dir, MANIFEST_NAME)
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(manifest, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)
    return path


def load_manifest(bundle_dir: str) -> Dict[str, Any]:
    with open(os.path.join(bundle_dir, MANIFEST_NAME)) as f:
        return json.load(f)


def _is_sha256_hex(value: Any) -> bool:
    return isinstance(value, str) and len(value) == 64 and all(c in "0123456789abcdef" for c in value)


def _validate_tokenizer(tokenizer: Any, bundle_dir: Optional[str]) -> None:
    """The optional ``tokenizer`` object; absent or null means the byte tokenizer."""
    if tokenizer is None:
        return
    if not isinstance(tokenizer, dict):
        raise ValueError("manifest: tokenizer must be an object")
    kind = tokenizer.get("type")
    if kind not in TOKENIZER_TYPES:
        raise ValueError(f"manifest: tokenizer.type must be one of {TOKENIZER_TYPES}, got {kind!r}")
    if kind == "byte":
        return
    path = tokenizer.get("path")
    if not isinstance(path, str) or not path or os.path.isabs(path) or ".." in path.split("/"):
        raise ValueError("manifest: tokenizer.path must be a file name relative to the bundle")
    digest = tokenizer.get("sha256")
    if digest is not None and not _is_sha256_hex(digest):
        raise ValueError("manifest: tokenizer.sha256 must be 64 lowercase hex digits")
    if bundle_dir is None:
        return
    full = os.path.join(bundle_dir, path)
    if not os.path.isfile(full):
        raise ValueError(f"manifest: tokenizer.path {path!r} does not exist")
    if digest is not None and sha256_file(full) != digest:
        raise ValueError(f"manifest: tokenizer.sha256 does not match {path!r}")


def _validate_example_prompts(manifest: Dict[str, Any]) -> None:
    """The optional ``example_prompts``: what the server's manifest reader also checks."""
    prompts = manifest.get("example_prompts")
    if prompts is None:
        return
    if not isinstance(prompts, list) or not all(isinstance(p, str) and p.strip() for p in prompts):
        raise ValueError("manifest: example_prompts must be a list of non-blank strings")
    tokenizer = manifest.get("tokenizer") or {"type": "byte"}
    if prompts and tokenizer.get("type") == "byte":
        longest = longest_prompt_tokens(prompts, manifest["state_dim"], manifest["state_input"])
        if longest > manifest["max_tokens"]:
            raise ValueError(f"manifest: an example prompt needs {longest} tokens > max_tokens {manifest['max_tokens']}")


def validate_manifest(manifest: Dict[str, Any], bundle_dir: Optional[str] = None) -> None:
    for field in REQUIRED_FIELDS:
        if field not in manifest:
            raise ValueError(f"manifest: missing field {field!r}")
    if manifest["format_version"] != FORMAT_VERSION:
        raise ValueError(f"manifest: format_version {manifest['format_version']!r} != {FORMAT_VERSION}")
    if manifest["dtype"] not in ("float32", "bfloat16"):
        raise ValueError("manifest: dtype must be float32 or bfloat16")
    if not 1 <= manifest["real_action_dim"] <= manifest["action_dim"]:
        raise ValueError("manifest: need 1 <= real_action_dim <= action_dim")
    norm = manifest["normalization"]
    mode = norm.get("mode")
    if mode not in NORMALIZATION_STATS:
        raise ValueError(f"manifest: normalization.mode must be one of {sorted(NORMALIZATION_STATS)}, got {mode!r}")
    for key, n in (("state", manifest["state_dim"]), ("actions", manifest["real_action_dim"])):
        if not isinstance(norm.get(key), dict):
            raise ValueError(f"manifest: normalization.{key} must be an object")
        for q in NORMALIZATION_STATS[mode]:
            values = norm[key].get(q)
            if not isinstance(values, list) or len(values) != n:
                raise ValueError(f"manifest: normalization.{key}.{q} must have {n} entries")
            if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
                raise ValueError(f"manifest: normalization.{key}.{q} must hold finite numbers")
        if mode in ("quantile", "lerobot_quantiles") and any(
            hi < lo for lo, hi in zip(norm[key]["q01"], norm[key]["q99"])
        ):
            raise ValueError(f"manifest: normalization.{key}.q99 must be >= q01 in every dim")
        eps = norm[key].get("eps")
        if mode == "lerobot_quantiles" and eps is not None and not (
            isinstance(eps, (int, float)) and not isinstance(eps, bool) and math.isfinite(eps) and eps > 0
        ):
            raise ValueError(f"manifest: normalization.{key}.eps must be a finite number > 0")
        if mode == "mean_std" and any(v < 0 for v in norm[key]["std"]):
            raise ValueError(f"manifest: normalization.{key}.std must be >= 0 in every dim")
    _validate_tokenizer(manifest.get("tokenizer"), bundle_dir)
    _validate_example_prompts(manifest)
    files = manifest["files"]
    if "prefix" not in files or "expert" not in files or files["expert"] is None:
        raise ValueError("manifest: files needs 'prefix' (entry or null) and 'expert'")
    if bundle_dir is None:
        return
    for part in ("prefix", "expert"):
        entry = files[part]
        if entry is None:
            continue
        path = os.path.join(bundle_dir, entry["path"])
        if not os.path.isfile(path):
            raise ValueError(f"manifest: files.{part}.path {entry['path']!r} does not exist")
        if sha256_file(path) != entry["sha256"]:
            raise ValueError(f"manifest: files.{part}.sha256 does not match {entry['path']!r}")
