"""A synthetic π0.5 checkpoint in openpi's (or LeRobot's) on-disk layout, for the import tests.

Usage (from model_export/):
    /usr/bin/python3 -m seam_export.synthetic_checkpoint --out DIR [--config tiny] [--seed 0]
        [--layout openpi|lerobot] [--legacy-names] [--dtype float32|bfloat16]
        [--asset-id synthetic] [--lm-head omit|copy|only] [--expert-lm-head] [--no-tokenizer]

Contract
- ``synthetic_policy(config, seed)``: pi05.build_policy(config, seed), then every parameter
  gets extra N(0, 0.02) noise from ``torch.Generator().manual_seed(seed)`` so that norm
  weights and biases are non-zero too (a mis-mapped key then changes the outputs).
- ``checkpoint_state_dict(policy, layout, legacy_names, lm_head, expert_lm_head)``: the
  tensors as openpi / LeRobot would save them. "openpi": pi05.py's keys; "lerobot": a
  ``model.`` prefix, and with ``legacy_names`` the older transformers PaliGemma names
  (``paligemma.language_model.model.*``, ``paligemma.vision_tower.*``,
  ``paligemma.multi_modal_projector.*``, ``paligemma.language_model.lm_head.weight``).
  ``lm_head``: "omit" (openpi's training save keeps embed_tokens of the tied pair), "copy"
  (both names, equal values) or "only" (only lm_head, as a safetensors save_model may
  keep). ``expert_lm_head`` adds the expert's unused ``gemma_expert.lm_head.weight``.
- ``write_synthetic_checkpoint(out, ...)`` writes ``out/model.safetensors`` through
  safetensors_io.save_file (``dtype`` "bfloat16" stores bf16 except what openpi keeps in
  float32: mixed_precision.keeps_fp32), ``out/assets/<asset_id>/norm_stats.json`` with
  non-trivial stats longer than any profile's dims (state 10, actions 32 entries:
  mean ~ U(−1, 1), std ~ U(0.1, 1), q01 = mean − 2·std, q99 = mean + 2·std), and, unless
  ``tokenizer=False``, ``out/tokenizer.model``: a SentencePiece BPE model (Debian's
  python3-sentencepiece) trained on π0.5 prompts ("Task: pick up the bowl, State: 12 200
  3;\\nAction: "), with PaliGemma's special ids (pad 0, eos 1, bos 2, unk 3), byte
  fallback (so "\\n" and any other byte encode) and at most ``cfg.lm.vocab_size`` pieces.
  Returns a ``SyntheticCheckpoint`` (paths and the policy that wrote it).
- Deterministic for a given (config, seed, options); pure CPU; tiny config in a second.
"""

import os

if __name__ == "__main__":
    from .cli_env import prepare_process

    prepare_process()

import argparse  # noqa: E402
import io  # noqa: E402
import json  # noqa: E402
import random  # noqa: E402
import sys  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from typing import Dict, List, Optional, Sequence  # noqa: E402

import torch  # noqa: E402

from .checkpoint_import import CHECKPOINT_FILE, EMBED_KEY, LM_HEAD_KEY, NORM_STATS_FILE  # noqa: E402
from .config import CONFIGS, get_config  # noqa: E402
from .mixed_precision import keeps_fp32  # noqa: E402
from .pi05 import Pi05Policy, build_policy  # noqa: E402
from .safetensors_io import save_file  # noqa: E402

LAYOUTS = ("openpi", "lerobot")
LM_HEAD_MODES = ("omit", "copy", "only")
EXPERT_LM_HEAD_KEY = "paligemma_with_expert.gemma_expert.lm_head.weight"
STATE_STATS_DIMS = 10
ACTION_STATS_DIMS = 32
SP_VOCAB_SIZE = 384  # 256 byte pieces + 4 specials + merges; fits the tiny config's 512
NOISE_STD = 0.02
_PG = "paligemma_with_expert.paligemma."
# Our name prefix -> the older transformers PaliGemma name (LeRobot may still hold these).
_LEGACY_NAMES = (
    (_PG + "model.language_model.", _PG + "language_model.model."),
    (_PG + "lm_head.", _PG + "language_model.lm_head."),
    (_PG + "model.vision_tower.", _PG + "vision_tower."),
    (_PG + "model.multi_modal_projector.", _PG + "multi_modal_projector."),
)
TASKS = (
    "pick up the bowl",
    "pick up the black bowl and place it on the plate",
    "put the cream cheese in the bowl",
    "open the top drawer and put the bowl inside",
    "turn on the stove",
    "push the plate to the front of the stove",
    "put both the alphabet soup and the tomato sauce in the basket",
    "close the microwave",
    "stack the red block on the green block",
    "move the cup to the left of the sink",
)


@dataclass
class SyntheticCheckpoint:
    directory: str
    weights: str
    norm_stats: str
    tokenizer: Optional[str]
    asset_id: str
    policy: Pi05Policy


@torch.no_grad()
def synthetic_policy(config: str = "tiny", seed: int = 0) -> Pi05Policy:
    policy = build_policy(get_config(config), seed)
    generator = torch.Generator().manual_seed(seed)
    for param in policy.parameters():  # tied embed/lm_head is visited once
        param.add_(torch.randn(param.shape, generator=generator) * NOISE_STD)
    return policy


def _legacy_name(name: str) -> str:
    for ours, old in _LEGACY_NAMES:
        if name.startswith(ours):
            return old + name[len(ours):]
    return name


def checkpoint_state_dict(
    policy: Pi05Policy,
    layout: str = "openpi",
    legacy_names: bool = False,
    lm_head: str = "omit",
    expert_lm_head: bool = False,
) -> Dict[str, torch.Tensor]:
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if lm_head not in LM_HEAD_MODES:
        raise ValueError(f"lm_head must be one of {LM_HEAD_MODES}, got {lm_head!r}")
    if legacy_names and layout != "lerobot":
        raise ValueError("legacy_names needs layout 'lerobot'")
    tensors = {k: v.detach().clone() for k, v in policy.state_dict().items()}
    if lm_head == "omit":
        del tensors[LM_HEAD_KEY]
    elif lm_head == "only":
        del tensors[EMBED_KEY]
    if expert_lm_head:
        generator = torch.Generator().manual_seed(1234)
        vocab, width = policy.cfg.lm.vocab_size, policy.cfg.expert.width
        tensors[EXPERT_LM_HEAD_KEY] = torch.randn(vocab, width, generator=generator) * NOISE_STD
    if layout == "openpi":
        return tensors
    renamed = {}
    for name, tensor in tensors.items():
        renamed["model." + (_legacy_name(name) if legacy_names else name)] = tensor
    return renamed


def synthetic_norm_stats(seed: int) -> Dict[str, Dict[str, Dict[str, List[float]]]]:
    generator = torch.Generator().manual_seed(seed + 1)
    stats = {}
    for key, dims in (("state", STATE_STATS_DIMS), ("actions", ACTION_STATS_DIMS)):
        mean = torch.rand(dims, generator=generator, dtype=torch.float64) * 2 - 1
        std = torch.rand(dims, generator=generator, dtype=torch.float64) * 0.9 + 0.1
        stats[key] = {
            "mean": [round(v, 6) for v in mean.tolist()],
            "std": [round(v, 6) for v in std.tolist()],
            "q01": [round(v, 6) for v in (mean - 2 * std).tolist()],
            "q99": [round(v, 6) for v in (mean + 2 * std).tolist()],
        }
    return {"norm_stats": stats}


def training_prompts(count: int, seed: int) -> List[str]:
    """π0.5 prompts with discretized states, split at the newline (one sentence a line)."""
    rng = random.Random(seed)
    lines = []
    for _ in range(count):
        state = " ".join(str(rng.randrange(256)) for _ in range(8))
        prompt = f"Task: {rng.choice(TASKS)}, State: {state};\nAction: "
        lines.extend(prompt.split("\n"))
    return lines


def train_sentencepiece(path: str, vocab_size: int = SP_VOCAB_SIZE, seed: int = 0) -> str:
    import sentencepiece  # Debian's python3-sentencepiece (scripts/deps.sh)

    model = io.BytesIO()
    sentencepiece.SentencePieceTrainer.train(
        sentence_iterator=iter(training_prompts(400, seed)),
        model_writer=model,
        model_type="bpe",
        vocab_size=vocab_size,
        hard_vocab_limit=False,
        byte_fallback=True,
        character_coverage=1.0,
        normalization_rule_name="identity",
        remove_extra_whitespaces=False,
        split_digits=True,
        pad_id=0,
        eos_id=1,
        bos_id=2,
        unk_id=3,
        num_threads=1,
        minloglevel=2,
    )
    with open(path, "wb") as f:
        f.write(model.getvalue())
    return path


def write_synthetic_checkpoint(
    out: str,
    config: str = "tiny",
    seed: int = 0,
    layout: str = "openpi",
    legacy_names: bool = False,
    dtype: str = "float32",
    asset_id: str = "synthetic",
    lm_head: str = "omit",
    expert_lm_head: bool = False,
    tokenizer: bool = True,
) -> SyntheticCheckpoint:
    if dtype not in ("float32", "bfloat16"):
        raise ValueError(f"dtype must be float32 or bfloat16, got {dtype!r}")
    policy = synthetic_policy(config, seed)
    tensors = checkpoint_state_dict(policy, layout, legacy_names, lm_head, expert_lm_head)
    if dtype == "bfloat16":
        unprefixed = (lambda n: n[len("model."):]) if layout == "lerobot" else (lambda n: n)
        tensors = {n: t if keeps_fp32(unprefixed(n)) else t.to(torch.bfloat16) for n, t in tensors.items()}
    os.makedirs(out, exist_ok=True)
    weights = os.path.join(out, CHECKPOINT_FILE)
    save_file(tensors, weights, metadata={"format": "pt", "writer": "seam_export.synthetic_checkpoint"})
    assets = os.path.join(out, "assets", asset_id)
    os.makedirs(assets, exist_ok=True)
    norm_stats = os.path.join(assets, NORM_STATS_FILE)
    with open(norm_stats, "w") as f:
        json.dump(synthetic_norm_stats(seed), f, indent=2)
        f.write("\n")
    vocab = min(SP_VOCAB_SIZE, policy.cfg.lm.vocab_size)
    tokenizer_path = train_sentencepiece(os.path.join(out, "tokenizer.model"), vocab, seed) if tokenizer else None
    return SyntheticCheckpoint(out, weights, norm_stats, tokenizer_path, asset_id, policy)


def _parse(argv: Optional[Sequence[str]]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m seam_export.synthetic_checkpoint", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--out", required=True, help="checkpoint directory (created if missing)")
    parser.add_argument("--config", default="tiny", choices=sorted(CONFIGS))
    parser.add_argument("--seed", default=0, type=int)
    parser.add_argument("--layout", default="openpi", choices=LAYOUTS)
    parser.add_argument("--legacy-names", action="store_true", help="older transformers names (lerobot only)")
    parser.add_argument("--dtype", default="float32", choices=("float32", "bfloat16"))
    parser.add_argument("--asset-id", default="synthetic")
    parser.add_argument("--lm-head", default="omit", choices=LM_HEAD_MODES)
    parser.add_argument("--expert-lm-head", action="store_true", help="add the unused gemma_expert.lm_head.weight")
    parser.add_argument("--no-tokenizer", action="store_true")
    return parser.parse_args(argv)


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parse(argv)
    torch.set_num_threads(1)
    try:
        ckpt = write_synthetic_checkpoint(
            args.out,
            config=args.config,
            seed=args.seed,
            layout=args.layout,
            legacy_names=args.legacy_names,
            dtype=args.dtype,
            asset_id=args.asset_id,
            lm_head=args.lm_head,
            expert_lm_head=args.expert_lm_head,
            tokenizer=not args.no_tokenizer,
        )
    except ValueError as e:
        print(f"synthetic_checkpoint: {e}", file=sys.stderr, flush=True)
        return 2
    print(f"[synthetic] wrote {ckpt.weights}, {ckpt.norm_stats}" + (f", {ckpt.tokenizer}" if ckpt.tokenizer else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
