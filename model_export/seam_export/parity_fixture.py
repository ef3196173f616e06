"""CLI: write the C++ parity fixture for a bundle (parity.json + parity_tensors.pt).

Usage (from model_export/):
    /usr/bin/python3 -m seam_export.parity_fixture --bundle DIR --out DIR

Contract
- Loads the bundle's TorchScript files (after checking the manifest and checksums) and runs
  them, not the eager modules. B = 3 rows of random inputs from a fixed generator: pixels in
  [−1, 1]; image_mask has row 1's camera 1 and row 2's camera 2 missing (their pixels are
  zeroed to −1, as the server would send them); token_mask keeps [T, T/2, 3] leading tokens
  per row, padding token id 0. An expert-only bundle (files.prefix null) gets random K, V
  ~ N(0, 1) and the prefix_mask implied by those masks instead of running prefix.pt.
- Noise rows from seeds [11, 22, 33] (noise.row_noise). The tail is rows K: (K =
  default_execute_steps) of a baseline chunk sampled from seeds [101, 202, 303], real dims
  only: [B, H − K, real_action_dim] (40 rows for the built-in configs).
- Cases (reference_sampler.sample, N = 10 steps): baseline; VLS (λ, M, dims) =
  (0.1, 20, all), (0.2, 5, all), (0.05, 40, [0, 1, 2]), (0.15, 45, all) (M clamped to the tail
  length), (0.0, 20, all) (must equal baseline bit-for-bit; asserted here).
- parity.json = {"num_steps", "seeds", "tail_seeds", "cases": [{"name", "guidance":
  "none"|"vls", "lambda", "window", "dims"}]}; "dims" lists real-dim indices explicitly
  ([] for the baseline, whose lambda and window are 0).
- parity_tensors.pt is a torch.jit.script'ed module whose buffers are images, image_mask
  (bool), tokens (int64), token_mask (bool), K, V, prefix_mask (bool), noise [B, H, D],
  tail [B, L, R] and case<i>_chunk [B, H, D] for case index i; read them in C++ with
  ``module.attr(name).toTensor()``.
"""

import os

if __name__ == "__main__":
    from .cli_env import prepare_process

    prepare_process()

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from typing import Any, Dict, List, Optional, Sequence, Tuple  # noqa: E402

import torch  # noqa: E402
from torch import Tensor, nn  # noqa: E402

from .config import get_config  # noqa: E402
from .manifest import load_manifest, validate_manifest  # noqa: E402
from .noise import batch_noise  # noqa: E402
from .reference_sampler import VLSParams, sample  # noqa: E402

BATCH = 3
NUM_STEPS = 10
SEEDS = [11, 22, 33]
TAIL_SEEDS = [101, 202, 303]
INPUT_SEED = 1234
# (name, lambda, window, dims or None for all real dims); the first case is unguided.
VLS_CASES: List[Tuple[str, float, int, Optional[List[int]]]] = [
    ("vls_l0.1_m20_all", 0.1, 20, None),
    ("vls_l0.2_m5_all", 0.2, 5, None),
    ("vls_l0.05_m40_pos", 0.05, 40, [0, 1, 2]),
    ("vls_l0.15_m45_all_clamped", 0.15, 45, None),
    ("vls_l0.0_m20_all", 0.0, 20, None),
]
JSON_NAME = "parity.json"
TENSORS_NAME = "parity_tensors.pt"


class TensorStore(nn.Module):
    """A module that only carries named buffers (scripted so LibTorch can load it)."""

    def __init__(self, tensors: Dict[str, Tensor]):
        super().__init__()
        for name, value in tensors.items():
            self.register_buffer(name, value.detach().clone().contiguous())

    def forward(self) -> int:
        return 0


def make_inputs(manifest: Dict[str, Any], vocab_size: int) -> Dict[str, Tensor]:
    g = torch.Generator().manual_seed(INPUT_SEED)
    c = len(manifest["cameras"])
    s = manifest["image_size"]
    t = manifest["max_tokens"]
    images = torch.rand(BATCH, c, 3, s, s, generator=g) * 2.0 - 1.0
    image_mask = torch.ones(BATCH, c, dtype=torch.bool)
    if c > 1:
        image_mask[1, 1] = False
    if c > 2:
        image_mask[2, 2] = False
    images[~image_mask] = -1.0
    lengths = [t, max(1, t // 2), min(3, t)]
    tokens = torch.zeros(BATCH, t, dtype=torch.int64)
    token_mask = torch.zeros(BATCH, t, dtype=torch.bool)
    for row, n in enumerate(lengths):
        tokens[row, :n] = torch.randint(1, vocab_size, (n,), generator=g)
        token_mask[row, :n] = True
    return {"images": images, "image_mask": image_mask, "tokens": tokens, "token_mask": token_mask}


def _synthetic_cache(manifest: Dict[str, Any], inputs: Dict[str, Tensor]) -> Tuple[Tensor, Tensor, Tensor]:
    g = torch.Generator().manual_seed(INPUT_SEED + 1)
    p = manifest["prefix_len"]
    n_img = (p - manifest["max_tokens"]) // len(manifest["cameras"])
    shape = (manifest["num_layers"], BATCH, p, manifest["head_dim"])
    K = torch.randn(*shape, generator=g)
    V = torch.randn(*shape, generator=g)
    image_tokens = inputs["image_mask"][:, :, None].expand(BATCH, len(manifest["cameras"]), n_img)
    prefix_mask = torch.cat([image_tokens.reshape(BATCH, -1), inputs["token_mask"]], dim=1)
    return K, V, prefix_mask


def _case_json(name: str, lam: float, window: int, dims: Sequence[int], guided: bool) -> Dict[str, Any]:
    return {
        "name": name,
        "guidance": "vls" if guided else "none",
        "lambda": float(lam),
        "window": int(window),
        "dims": [int(d) for d in dims],
    }


def build_fixture(bundle: str, out: str) -> Dict[str, Any]:
    manifest = load_manifest(bundle)
    validate_manifest(manifest, bundle)
    vocab = get_config(manifest["config"]).lm.vocab_size
    h, d, real = manifest["horizon"], manifest["action_dim"], manifest["real_action_dim"]
    k_exec = manifest["default_execute_steps"]
    inputs = make_inputs(manifest, vocab)
    files = manifest["files"]
    expert = torch.jit.load(os.path.join(bundle, files["expert"]["path"]))
    with torch.no_grad():
        if files["prefix"] is not None:
            prefix = torch.jit.load(os.path.join(bundle, files["prefix"]["path"]))
            K, V, prefix_mask = prefix(
                inputs["images"], inputs["image_mask"], inputs["tokens"], inputs["token_mask"]
            )
        else:
            K, V, prefix_mask = _synthetic_cache(manifest, inputs)

    noise = batch_noise(SEEDS, h, d)
    previous = sample(expert, K, V, prefix_mask, batch_noise(TAIL_SEEDS, h, d), NUM_STEPS)
    tail = previous[:, k_exec:, :real].clone()
    all_dims = list(range(real))

    cases = [_case_json("baseline", 0.0, 0, [], guided=False)]
    chunks = [sample(expert, K, V, prefix_mask, noise, NUM_STEPS)]
    for name, lam, window, dims in VLS_CASES:
        use = all_dims if dims is None else dims
        cases.append(_case_json(name, lam, window, use, guided=True))
        chunks.append(sample(expert, K, V, prefix_mask, noise, NUM_STEPS, VLSParams(lam, window, tail, use)))
    for case, chunk in zip(cases, chunks):
        if case["guidance"] == "vls" and case["lambda"] == 0.0 and not torch.equal(chunk, chunks[0]):
            raise AssertionError(f"{case['name']}: lambda = 0 must reproduce the baseline exactly")

    tensors: Dict[str, Tensor] = dict(inputs)
    tensors.update({"K": K, "V": V, "prefix_mask": prefix_mask, "noise": noise, "tail": tail})
    for i, chunk in enumerate(chunks):
        tensors[f"case{i}_chunk"] = chunk
    os.makedirs(out, exist_ok=True)
    torch.jit.save(torch.jit.script(TensorStore(tensors)), os.path.join(out, TENSORS_NAME))
    spec = {"num_steps": NUM_STEPS, "seeds": list(SEEDS), "tail_seeds": list(TAIL_SEEDS), "cases": cases}
    with open(os.path.join(out, JSON_NAME), "w") as f:
        json.dump(spec, f, indent=2)
        f.write("\n")
    return spec


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m seam_export.parity_fixture", description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", required=True, help="bundle directory (manifest.json, *.pt)")
    parser.add_argument("--out", required=True, help="output directory (created if missing)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    spec = build_fixture(args.bundle, args.out)
    print(f"[parity] wrote {len(spec['cases'])} cases to {args.out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
