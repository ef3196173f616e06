"""Writes a bundle's own weights again with the current module code.

    /usr/bin/python3 -m seam_export.reexport --bundle IN --out OUT

A bundle's TorchScript files freeze the code they were exported with. This reads IN's
weights (the state dicts of prefix.pt and expert.pt), loads them into a fresh policy of
IN's config built by today's code, and writes OUT with IN's name, seed and normalization.
Float32 numerics are unchanged where the code only gained no-op casts: for example the
chunk-MLP policies, whose Linears became mixed_precision.Linear so that seam-server can
serve them with --compute-dtype bfloat16. The script checks this before writing: both
bundles must give the same velocity on a random input (exactly, or it refuses).
Needs Debian's python3-torch (only /usr/bin/python3 has it).
"""
import argparse
import json
import os
import sys

import torch

from .chunk_mlp import ChunkMLPPolicy
from .config import get_config
from .export import write_bundle


def _velocity(prefix, expert, manifest, seed=0):
    g = torch.Generator().manual_seed(seed)
    C, S, T = len(manifest["cameras"]), manifest["image_size"], manifest["max_tokens"]
    obs = (torch.rand(2, C, 3, S, S, generator=g) * 2 - 1, torch.ones(2, C, dtype=torch.bool),
           torch.randint(0, 256, (2, T), generator=g), torch.ones(2, T, dtype=torch.bool))
    with torch.no_grad():
        K, V, mask = prefix(*obs)
        x = torch.randn(2, manifest["horizon"], manifest["action_dim"], generator=g)
        return expert(x, torch.full((2,), 0.5), K, V, mask)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", required=True)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    manifest = json.load(open(os.path.join(args.bundle, "manifest.json")))
    cfg = get_config(manifest["config"])
    if cfg.architecture != "chunk_mlp":
        raise SystemExit(f"reexport: config {cfg.name!r} is not a chunk-MLP policy; only those are supported")
    policy = ChunkMLPPolicy(cfg)
    old_prefix = torch.jit.load(os.path.join(args.bundle, manifest["files"]["prefix"]["path"])).eval()
    old_expert = torch.jit.load(os.path.join(args.bundle, manifest["files"]["expert"]["path"])).eval()
    # strict=False: a TorchScript file's state dict also holds the non-persistent buffers
    # (the label hash, the time embedding's frequencies), which the constructor rebuilds.
    # Missing weights would change the velocity, which the check below refuses.
    policy.prefix_module.load_state_dict(old_prefix.state_dict(), strict=False)
    policy.expert_module.load_state_dict(old_expert.state_dict(), strict=False)
    written = write_bundle(policy.eval(), manifest["seed"], args.out, name=manifest["name"],
                           normalization=manifest.get("normalization"),
                           example_prompts=manifest.get("example_prompts"))
    new_prefix = torch.jit.load(os.path.join(args.out, written["files"]["prefix"]["path"])).eval()
    new_expert = torch.jit.load(os.path.join(args.out, written["files"]["expert"]["path"])).eval()
    if not torch.equal(_velocity(old_prefix, old_expert, manifest), _velocity(new_prefix, new_expert, manifest)):
        raise SystemExit("reexport: the new bundle does not compute what the old one does; not using it")
    print(f"reexport: {args.bundle} -> {args.out}: same velocity, bit for bit")
    return 0


if __name__ == "__main__":
    sys.exit(main())
