"""Writes the reference for the C++ import end-to-end test: what serving an imported bundle must give.

Usage (from model_export/):
    /usr/bin/python3 tests/make_import_reference.py --bundle DIR --out FILE.json

For a bundle made by seam_export.import_checkpoint (SentencePiece tokenizer, checkpoint
norm stats), the file holds
- "tokenizer": prompts with discretized states, their full prompt text and the ids Python's
  sentencepiece gives (BOS first), for tests/integration/checkpoint_import_test.cc to compare
  with the server's plugin tokenizer;
- "infer": one request (robot-unit state, prompt, raw uint8 images at image_size for the
  first two camera slots, the third absent, explicit initial noise [H, D]) and the chunk the
  server must answer: the bundle's own TorchScript files run by the reference sampler
  (baseline, N = default_num_steps), unnormalized with the manifest's action stats on the
  real dims, in robot units [H, real_action_dim].
The server's preprocessing is mirrored exactly: pixels x/255·2−1 (no resampling at the exact
size), a missing camera is −1 with its mask false, tokens padded with 0 to max_tokens.
"""

import argparse
import json
import os
import sys

import numpy as np
import sentencepiece
import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from seam_export.manifest import load_manifest, validate_manifest  # noqa: E402
from seam_export.prompt import QuantileNormalizer, clean_prompt, prompt_text  # noqa: E402
from seam_export.reference_sampler import sample  # noqa: E402

SEED = 4242
PROMPTS = [
    "pick up the black bowl and place it on the plate",
    "open the top drawer",
    "  put_the_cream_cheese in the bowl\n",
    "turn on the stove",
]


def _sp_ids(processor, text):
    return [processor.bos_id()] + list(processor.encode(text))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", required=True)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)

    m = load_manifest(args.bundle)
    validate_manifest(m, args.bundle)
    if m["tokenizer"]["type"] != "sentencepiece":
        raise SystemExit("the bundle must use a SentencePiece tokenizer")
    processor = sentencepiece.SentencePieceProcessor(model_file=os.path.join(args.bundle, m["tokenizer"]["path"]))
    norm = m["normalization"]
    if norm["mode"] != "quantile":
        raise SystemExit("this reference mirrors quantile normalization only")
    state_norm = QuantileNormalizer(norm["state"]["q01"], norm["state"]["q99"])
    action_norm = QuantileNormalizer(norm["actions"]["q01"], norm["actions"]["q99"])
    rng = np.random.default_rng(SEED)

    def state_in_range():
        lo, hi = np.array(norm["state"]["q01"]), np.array(norm["state"]["q99"])
        return (lo + rng.uniform(0.05, 0.95, size=lo.shape) * (hi - lo)).astype(np.float32)

    cases = []
    for prompt in PROMPTS:
        state = state_in_range()
        text = prompt_text(clean_prompt(prompt), state_norm.normalize(state))
        cases.append({"prompt": prompt, "state": state.tolist(), "text": text, "ids": _sp_ids(processor, text)})

    size, cameras, horizon, dim = m["image_size"], m["cameras"], m["horizon"], m["action_dim"]
    state = state_in_range()
    prompt = PROMPTS[0]
    ids = _sp_ids(processor, prompt_text(clean_prompt(prompt), state_norm.normalize(state)))
    tokens = torch.zeros(1, m["max_tokens"], dtype=torch.int64)
    tokens[0, : len(ids)] = torch.tensor(ids)
    token_mask = torch.zeros(1, m["max_tokens"], dtype=torch.bool)
    token_mask[0, : len(ids)] = True
    pixels = [rng.integers(0, 256, size=(size, size, 3), dtype=np.uint8) for _ in range(2)]
    images = -torch.ones(1, len(cameras), 3, size, size)
    image_mask = torch.zeros(1, len(cameras), dtype=torch.bool)
    for slot, image in enumerate(pixels):
        as_float = torch.from_numpy(image.astype(np.float32)).permute(2, 0, 1)
        images[0, slot] = as_float / 255.0 * 2.0 - 1.0
        image_mask[0, slot] = True
    noise = torch.from_numpy(rng.standard_normal((1, horizon, dim)).astype(np.float32))

    prefix = torch.jit.load(os.path.join(args.bundle, m["files"]["prefix"]["path"]))
    expert = torch.jit.load(os.path.join(args.bundle, m["files"]["expert"]["path"]))
    with torch.no_grad():
        K, V, mask = prefix(images, image_mask, tokens, token_mask)
        chunk = sample(expert, K, V, mask, noise, m["default_num_steps"])
    real = m["real_action_dim"]
    actions = action_norm.unnormalize(chunk[0, :, :real].numpy())

    reference = {
        "format": "import-reference/1",
        "tokenizer": cases,
        "infer": {
            "prompt": prompt,
            "state": state.tolist(),
            "cameras": cameras[:2],
            "images": [image.reshape(-1).tolist() for image in pixels],
            "image_size": size,
            "noise": noise.reshape(-1).tolist(),
            "num_steps": m["default_num_steps"],
            "actions": actions.reshape(-1).tolist(),
            "normalized_chunk_real": chunk[0, :, :real].reshape(-1).tolist(),
        },
    }
    with open(args.out, "w") as f:
        json.dump(reference, f)
    print(f"import reference: {len(cases)} tokenizer cases, one {horizon}x{real} chunk -> {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
