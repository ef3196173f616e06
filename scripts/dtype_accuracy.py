#!/usr/bin/python3
"""How far a faster compute dtype moves a bundle's outputs from float32 (docs/performance.md).

    /usr/bin/python3 scripts/dtype_accuracy.py FP32_BUNDLE BF16_BUNDLE [--json OUT] [--seeds 3]

BF16_BUNDLE is the same weights exported with --dtype bfloat16; seam-server's
--compute-dtype bfloat16 casts a float32 bundle to exactly that at load (the C++ test
BundleLoadingTest.ServeTimeBfloat16EqualsTheBfloat16Export checks it bit for bit), so its
figures are the serve-time setting's too. For each seed: a random observation (three
images in [-1, 1], a 20-token prompt), the prefix K/V of both bundles, then the same
N-step Euler loop (t from 1 to 0, x += dt * v) from the same noise. Printed and written:
- kv_rel: ||K_bf16 - K_fp32|| / ||K_fp32||, and the same for V;
- chunk_rel_max: max |a_bf16 - a_fp32| / max |a_fp32| over the chunk (its largest error
  relative to the chunk's scale), and chunk_rel_norm: the norm ratio.
Needs Debian's python3-torch (only /usr/bin/python3 has it).
"""
import argparse
import json
import sys

import torch


def load(bundle):
    manifest = json.load(open(f"{bundle}/manifest.json"))
    prefix = torch.jit.load(f"{bundle}/{manifest['files']['prefix']['path']}").eval()
    expert = torch.jit.load(f"{bundle}/{manifest['files']['expert']['path']}").eval()
    return manifest, prefix, expert


def chunk(manifest, prefix, expert, obs, noise, steps):
    with torch.no_grad():
        K, V, mask = prefix(*obs)
        x = noise.clone()
        dt = -1.0 / steps
        for i in range(steps):
            t = torch.full((x.shape[0],), 1.0 + i * dt)
            x = x + dt * expert(x, t, K, V, mask)
    return K, V, x[..., : manifest["real_action_dim"]]


def rel(a, b):
    return float((a.float() - b.float()).norm() / b.float().norm())


def main(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fp32")
    parser.add_argument("bf16")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    torch.set_num_threads(2)
    m32, p32, e32 = load(args.fp32)
    m16, p16, e16 = load(args.bf16)
    C, S, T = len(m32["cameras"]), m32["image_size"], m32["max_tokens"]
    H, D, N = m32["horizon"], m32["action_dim"], m32["default_num_steps"]
    rows = []
    for seed in range(args.seeds):
        g = torch.Generator().manual_seed(seed)
        images = torch.rand(1, C, 3, S, S, generator=g) * 2 - 1
        tokens = torch.randint(0, 1000, (1, T), generator=g)
        token_mask = torch.zeros(1, T, dtype=torch.bool)
        token_mask[:, :20] = True
        obs = (images, torch.ones(1, C, dtype=torch.bool), tokens, token_mask)
        noise = torch.randn(1, H, D, generator=g)
        K32, V32, a32 = chunk(m32, p32, e32, obs, noise, N)
        K16, V16, a16 = chunk(m16, p16, e16, obs, noise, N)
        row = {"seed": seed, "k_rel": rel(K16, K32), "v_rel": rel(V16, V32),
               "chunk_rel_max": float((a16 - a32).abs().max() / a32.abs().max()),
               "chunk_rel_norm": rel(a16, a32)}
        rows.append(row)
        print(" ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))
    summary = {k: max(r[k] for r in rows) for k in ("k_rel", "v_rel", "chunk_rel_max", "chunk_rel_norm")}
    print("worst over seeds:", " ".join(f"{k}={v:.3g}" for k, v in summary.items()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"fp32": args.fp32, "bf16": args.bf16, "config": m32["config"], "steps": N,
                       "per_seed": rows, "worst": summary}, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
