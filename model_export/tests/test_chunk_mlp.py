"""chunk_mlp.py: π0.5's bundle contract around an MLP: the condition it reads from the prompt,
its programs' attributes and shapes, and a trained export that the closed loop can load."""

import os

import numpy as np
import pytest
import torch

import synthetic_demos
from seam_export.chunk_mlp import ChunkMLPPolicy, init_chunk_mlp
from seam_export.config import CONFIGS, count_params
from seam_export.manifest import load_manifest, validate_manifest
from seam_export.prompt import PromptEncoder, discretize_state, state_bin_centres
from seam_export.train import TrainArgs, train

CFG = CONFIGS["bifurcation-mlp"]


def _inputs(prompts, states):
    enc = PromptEncoder(CFG.max_tokens, CFG.state_input)
    rows = [enc.encode(p, s) for p, s in zip(prompts, states)]
    tokens = torch.from_numpy(np.stack([r[0] for r in rows]))
    mask = torch.from_numpy(np.stack([r[1] for r in rows]))
    b = len(prompts)
    s = CFG.vision.image_size
    return torch.full((b, CFG.num_cameras, 3, s, s), -1.0), torch.zeros(b, CFG.num_cameras, dtype=torch.bool), \
        tokens, mask


@pytest.fixture(scope="module")
def policy():
    return init_chunk_mlp(ChunkMLPPolicy(CFG), seed=0).eval()


def test_the_prefix_reads_the_state_bins_and_the_task_from_the_prompt(policy):
    states = np.array([[0.5, -0.25, 0.0, 1.0], [0.5, -0.25, 0.0, 1.0], [-0.9, 0.9, 1.0, 0.0]], np.float32)
    prompts = ["reach past pillar", "carry past block", "reach past pillar"]
    with torch.no_grad():
        K, V, mask = policy.prefix_module(*_inputs(prompts, states))
    assert K.shape == (1, 3, CFG.prefix_len, CFG.head_dim) and torch.equal(K, V)
    c = K[0, :, 0, :]
    expected = state_bin_centres([discretize_state(s) for s in states])
    assert torch.equal(c[:, :4], torch.from_numpy(expected))
    assert torch.equal(c[0, 4:], c[2, 4:]) and not torch.equal(c[0, 4:], c[1, 4:])  # task, not state
    assert torch.count_nonzero(K[0, :, 1:]) == 0 and torch.count_nonzero(c[:, 4 + CFG.chunk_mlp_task_dim:]) == 0
    assert mask.shape == (3, CFG.prefix_len) and not mask[:, 0].any()  # the masked camera slot


def test_the_label_hash_gives_each_task_label_its_own_row_whatever_the_state():
    cfg = CONFIGS["bifurcation-label-mlp"]
    label_policy = init_chunk_mlp(ChunkMLPPolicy(cfg), seed=0).eval()
    # Labels that share most bytes, which the mean of token embeddings nearly merges.
    prompts = ["reach past pillar", "reach past two pillars", "carry past pillar", "reach past pillar"]
    states = np.array([[0.5, -0.25, 0.0, 1.0], [0.5, -0.25, 0.0, 1.0], [0.5, -0.25, 0.0, 1.0],
                       [-0.9, 0.9, 1.0, 0.0]], np.float32)
    with torch.no_grad():
        K, _, _ = label_policy.prefix_module(*_inputs(prompts, states))
    task = K[0, :, 0, 4:4 + cfg.chunk_mlp_task_dim]
    assert torch.equal(task[0], task[3])  # the same label: the same row, the state aside
    assert not torch.equal(task[0], task[1]) and not torch.equal(task[0], task[2])
    rows = label_policy.prefix_module.task_embedding.weight
    assert any(torch.equal(task[1], r) for r in rows)  # a row of the table, not a mix
    norms = task.norm(dim=1)
    assert torch.all((norms > 0.5) & (norms < 2.0))  # of the state's scale
    scripted = torch.jit.script(label_policy.prefix_module)
    with torch.no_grad():
        assert torch.equal(scripted(*_inputs(prompts, states))[0], K)


def test_the_expert_keeps_rows_apart_and_pads_the_unused_dims(policy):
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        K, V, mask = policy.prefix_module(*_inputs(["reach past pillar"] * 2, np.zeros((2, 4), np.float32)))
        x = torch.randn(2, CFG.horizon, CFG.action_dim, generator=g)
        v = policy.expert_module(x, torch.tensor([0.2, 0.8]), K, V, mask)
        assert v.shape == x.shape and torch.all(v[:, :, CFG.real_action_dim:] == 0)
        x2 = x.clone()
        x2[1, -1, 0] += 1.0
        v2 = policy.expert_module(x2, torch.tensor([0.2, 0.8]), K, V, mask)
    assert torch.equal(v2[0], v[0]) and not torch.equal(v2[1, 0], v[1, 0])
    with pytest.raises(RuntimeError, match="x_t must be"):
        policy.expert_module(x[:, :-1], torch.tensor([0.2, 0.8]), K, V, mask)


def test_scripted_programs_carry_the_attributes_the_runtime_checks(policy):
    prefix = torch.jit.script(policy.prefix_module)
    expert = torch.jit.script(policy.expert_module)
    assert (prefix.num_layers, prefix.head_dim, prefix.prefix_len) == (1, CFG.head_dim, CFG.prefix_len)
    assert (prefix.image_size, prefix.num_cameras, prefix.max_tokens) == (16, 1, CFG.max_tokens)
    assert (expert.horizon, expert.action_dim, expert.prefix_len) == (CFG.horizon, CFG.action_dim, CFG.prefix_len)
    assert policy.counts() == (count_params(CFG)["prefix"], count_params(CFG)["expert"])


def test_a_short_training_exports_a_valid_bundle(tmp_path):
    demos = synthetic_demos.write(str(tmp_path / "demos.json"), episodes_per_task=3)
    out = tmp_path / "bundle"
    summary = train(TrainArgs(demos=demos, out=str(out), config="bifurcation-mlp", steps=4, batch=8, draws=1,
                              warmup=1, log_every=2, eval_every=2, eval_batch=4, holdout=0.25, camera="none",
                              state_bounds="workspace", autocast="bf16"), log=lambda _m: None)
    manifest = load_manifest(str(out))
    validate_manifest(manifest, str(out))
    assert manifest["config"] == "bifurcation-mlp" and manifest["num_layers"] == 1
    assert manifest["param_count"] == {"prefix": count_params(CFG)["prefix"], "expert": count_params(CFG)["expert"]}
    assert np.isfinite(summary["final_loss"]) and os.path.isfile(out / "expert.pt")


def test_reexport_keeps_the_velocity_and_the_expert_runs_with_bf16_weights(policy, tmp_path):
    from seam_export.export import write_bundle
    from seam_export.mixed_precision import keeps_fp32
    from seam_export.reexport import main as reexport

    write_bundle(policy, 0, str(tmp_path / "a"), name="chunk-mlp-test")
    assert reexport(["--bundle", str(tmp_path / "a"), "--out", str(tmp_path / "b")]) == 0
    manifest = load_manifest(str(tmp_path / "b"))
    expert = torch.jit.load(str(tmp_path / "b" / "expert.pt")).eval()
    # What seam-server's --compute-dtype bfloat16 does to it at load (KeepsFloat32).
    with torch.no_grad():
        for name, p in expert.named_parameters():
            if p.is_floating_point() and not keeps_fp32(name):
                p.data = p.data.to(torch.bfloat16)
        K = torch.zeros(1, 1, manifest["prefix_len"], manifest["head_dim"])
        K[0, :, 0, :4] = 0.5
        x = torch.randn(1, manifest["horizon"], manifest["action_dim"])
        v = expert(x, torch.full((1,), 0.5), K, K, torch.ones(1, manifest["prefix_len"], dtype=torch.bool))
    assert v.dtype == torch.float32 and torch.isfinite(v).all()
