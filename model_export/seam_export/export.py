"""CLI: write a model bundle (manifest.json, prefix.pt, expert.pt) for the C++ runtime.

Usage (from model_export/):
    /usr/bin/python3 -m seam_export.export --config {tiny,pi05-small,pi05} --seed INT --out DIR
        [--parts all|expert] [--fault none|raise|bad-shape] [--dtype float32|bfloat16]

Contract
- Deterministic: the same (config, seed, parts, fault) gives identical tensors, and from the
  CLI identical bytes (see cli_env.py); the expert's weights do not depend on ``--parts``.
- prefix.pt / expert.pt are ``torch.jit.script`` of the eval-mode PrefixModule / ExpertModule
  saved with ``torch.jit.save`` (no freezing, no optimize_for_inference); parameters are saved
  with requires_grad = False.
- ``--parts expert`` writes no prefix.pt (a stale one in DIR is removed), ``files.prefix`` is
  null and ``param_count.prefix`` is 0; the full pi05 prefix LM is never allocated.
- ``--fault raise``: expert.pt's forward raises RuntimeError("injected fault");
  ``--fault bad-shape``: expert.pt returns [B, H−1, D]. Both still carry valid manifests and
  checksums; the manifest ``name`` gets a ``-fault-<mode>`` suffix.
- An existing manifest.json in DIR is removed first; the new one is written last (atomically),
  after every file it names has been hashed.
- Progress stages with wall times go to stdout. Exit status 0 on success, 2 on bad arguments.
- ``write_bundle(policy, seed, out, ...)`` is the writing half, shared with the trainer
  (train.py): it scripts and saves an already built policy (any weights) and writes the
  manifest, with the data's normalization stats when given (random init: q01 = −1, q99 = +1).
  It switches the policy to eval mode and freezes its parameters first.
- ``dtype="bfloat16"`` (``--dtype``) casts the policy's weights in place with
  mixed_precision.cast_for_compute (norms, patch/position embeddings and the top-level
  projections stay float32, as openpi keeps them) and writes manifest dtype "bfloat16". The
  modules' inputs and outputs stay float32, so the runtime needs no change; bf16 halves the
  disk and memory and is meant for CUDA (CPU bf16 matmuls are slow).
"""

import os

if __name__ == "__main__":
    from .cli_env import prepare_process

    prepare_process()

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Any, Callable, Dict, Optional, Sequence  # noqa: E402

import torch  # noqa: E402

from .chunk_mlp import ChunkMLPPolicy  # noqa: E402
from .config import CONFIGS, get_config  # noqa: E402
from .expert import FAULTS, make_expert_module  # noqa: E402
from .mixed_precision import WEIGHT_DTYPES, cast_for_compute  # noqa: E402
from .manifest import MANIFEST_NAME, build_manifest, file_entry, write_manifest  # noqa: E402
from .pi05 import Pi05Policy, build_policy, split_counts  # noqa: E402
from .prefix import PrefixModule  # noqa: E402

PREFIX_FILE = "prefix.pt"
EXPERT_FILE = "expert.pt"
PARTS_CHOICES = {"all": ("prefix", "expert"), "expert": ("expert",)}


class _Stages:
    """Prints numbered stages with their wall time."""

    def __init__(self, log: Callable[[str], None]):
        self.log = log
        self.start = time.perf_counter()
        self.times: Dict[str, float] = {}

    def run(self, label: str, fn: Callable[[], Any]) -> Any:
        self.log(f"[export] {label} ...")
        t0 = time.perf_counter()
        result = fn()
        dt = time.perf_counter() - t0
        self.times[label] = dt
        self.log(f"[export] {label}: {dt:.2f}s")
        return result

    def total(self) -> float:
        return time.perf_counter() - self.start


def _script_and_save(module: torch.nn.Module, path: str) -> None:
    scripted = torch.jit.script(module.eval())
    torch.jit.save(scripted, path)


def export_bundle(
    config: str,
    seed: int,
    out: str,
    parts: str = "all",
    fault: str = "none",
    log: Optional[Callable[[str], None]] = None,
    dtype: str = "float32",
) -> Dict[str, Any]:
    """Write a bundle of a randomly initialised policy into ``out`` and return its manifest."""
    if parts not in PARTS_CHOICES:
        raise ValueError(f"parts must be one of {sorted(PARTS_CHOICES)}, got {parts!r}")
    if fault not in FAULTS:
        raise ValueError(f"fault must be one of {FAULTS}, got {fault!r}")
    cfg = get_config(config)
    log = log or (lambda msg: print(msg, flush=True))
    stages = _Stages(log)
    part_names = PARTS_CHOICES[parts]
    policy = stages.run(
        f"build {cfg.name} parts={','.join(part_names)} seed={seed}",
        lambda: build_policy(cfg, seed, part_names),
    )
    return write_bundle(policy, seed, out, fault=fault, log=log, stages=stages, dtype=dtype)


def write_bundle(
    policy: "Pi05Policy | ChunkMLPPolicy",
    seed: int,
    out: str,
    fault: str = "none",
    name: Optional[str] = None,
    normalization: Optional[Dict[str, Any]] = None,
    log: Optional[Callable[[str], None]] = None,
    stages: Optional[_Stages] = None,
    dtype: str = "float32",
    manifest_fields: Optional[Dict[str, Any]] = None,
    example_prompts: Optional[Sequence[str]] = None,
) -> Dict[str, Any]:
    """Script + save ``policy``'s parts into ``out``, then write the manifest (returned).

    ``example_prompts``: the task prompts the policy was trained on (the manifest's
    ``example_prompts``, which clients default to); a random-weight bundle has none.

    ``manifest_fields`` (checkpoint_import: tokenizer, camera_sources, source) are merged
    into the manifest before it is written, so no manifest ever names the wrong values.
    """
    if fault not in FAULTS:
        raise ValueError(f"fault must be one of {FAULTS}, got {fault!r}")
    if dtype not in WEIGHT_DTYPES:
        raise ValueError(f"dtype must be one of {sorted(WEIGHT_DTYPES)}, got {dtype!r}")
    cfg = policy.cfg
    log = log or (lambda msg: print(msg, flush=True))
    stages = stages or _Stages(log)
    policy.eval()
    policy.requires_grad_(False)
    if dtype != "float32":
        stages.run(f"cast weights to {dtype} (norms stay float32)",
                   lambda: cast_for_compute(policy, WEIGHT_DTYPES[dtype]))
    os.makedirs(out, exist_ok=True)
    stale_manifest = os.path.join(out, MANIFEST_NAME)
    if os.path.exists(stale_manifest):
        os.remove(stale_manifest)  # never leave a manifest naming half-written files
    chunk_mlp = isinstance(policy, ChunkMLPPolicy)
    if chunk_mlp and fault != "none":
        raise ValueError("fault variants exist for the pi05 architecture only")
    prefix_count, expert_count = policy.counts() if chunk_mlp else split_counts(policy)
    log(f"[export] parameters: prefix={prefix_count:,} expert={expert_count:,}")

    files: Dict[str, Optional[Dict[str, str]]] = {"prefix": None}
    prefix_path = os.path.join(out, PREFIX_FILE)
    if chunk_mlp:
        stages.run(f"script+save {PREFIX_FILE}", lambda: _script_and_save(policy.prefix_module, prefix_path))
        files["prefix"] = stages.run(f"sha256 {PREFIX_FILE}", lambda: file_entry(out, PREFIX_FILE))
    elif policy.has("prefix"):
        stages.run(f"script+save {PREFIX_FILE}", lambda: _script_and_save(PrefixModule(policy), prefix_path))
        files["prefix"] = stages.run(f"sha256 {PREFIX_FILE}", lambda: file_entry(out, PREFIX_FILE))
    elif os.path.exists(prefix_path):
        os.remove(prefix_path)
        log(f"[export] removed stale {prefix_path}")

    expert_path = os.path.join(out, EXPERT_FILE)
    expert_module = policy.expert_module if chunk_mlp else make_expert_module(policy, fault)
    stages.run(f"script+save {EXPERT_FILE} (fault={fault})", lambda: _script_and_save(expert_module, expert_path))
    files["expert"] = stages.run(f"sha256 {EXPERT_FILE}", lambda: file_entry(out, EXPERT_FILE))

    if name is None:
        name = cfg.display_name if fault == "none" else f"{cfg.display_name}-fault-{fault}"
    manifest = build_manifest(
        cfg, seed, {"prefix": prefix_count, "expert": expert_count}, files, name=name,
        normalization=normalization, dtype=dtype, example_prompts=example_prompts,
    )
    manifest.update(manifest_fields or {})
    write_manifest(out, manifest)
    sizes = {
        part: os.path.getsize(os.path.join(out, entry["path"]))
        for part, entry in files.items()
        if entry is not None
    }
    size_text = " ".join(f"{k}={v / 2**20:.1f}MiB" for k, v in sizes.items())
    log(f"[export] wrote {out} ({size_text}) in {stages.total():.2f}s")
    return manifest


def _parse(argv: Optional[Sequence[str]]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m seam_export.export", description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, choices=sorted(CONFIGS))
    parser.add_argument("--seed", required=True, type=int)
    parser.add_argument("--out", required=True, help="bundle directory (created if missing)")
    parser.add_argument("--parts", default="all", choices=sorted(PARTS_CHOICES))
    parser.add_argument("--fault", default="none", choices=list(FAULTS))
    parser.add_argument("--dtype", default="float32", choices=sorted(WEIGHT_DTYPES),
                        help="stored weight dtype; bfloat16 keeps norms in float32 (for CUDA)")
    return parser.parse_args(argv)


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parse(argv)
    torch.set_num_threads(1)
    export_bundle(args.config, args.seed, args.out, parts=args.parts, fault=args.fault, dtype=args.dtype)
    return 0


if __name__ == "__main__":
    sys.exit(main())
