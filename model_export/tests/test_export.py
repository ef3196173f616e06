"""Bundles on disk: manifest, checksums, TorchScript round trip, expert-only and fault bundles."""

import hashlib
import json
import os
import subprocess
import sys

import pytest
import torch

from seam_export.config import count_params
from seam_export.expert import ExpertModule
from seam_export.manifest import REQUIRED_FIELDS, load_manifest, validate_manifest
from seam_export.prefix import PrefixModule

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load(bundle, part):
    return torch.jit.load(os.path.join(bundle, load_manifest(bundle)["files"][part]["path"]))


def _prefix_args(inp):
    return inp["images"], inp["image_mask"], inp["tokens"], inp["token_mask"]


def test_manifest_fields_and_values(tiny_bundle, tiny_cfg):
    m = load_manifest(tiny_bundle)
    assert all(f in m for f in REQUIRED_FIELDS)
    validate_manifest(m, tiny_bundle)
    counts = count_params(tiny_cfg)
    assert m["format_version"] == 1 and m["dtype"] == "float32" and m["config"] == "tiny"
    assert m["name"] == "pi05-tiny" and m["seed"] == 7
    assert m["param_count"] == {"prefix": counts["prefix"], "expert": counts["expert"]}
    assert (m["horizon"], m["action_dim"], m["real_action_dim"]) == (50, 32, 7)
    assert (m["default_num_steps"], m["default_execute_steps"]) == (10, 10)
    assert m["cameras"] == ["base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"]
    assert (m["image_size"], m["max_tokens"], m["state_dim"]) == (56, 128, 8)
    assert m["state_input"] in ("discrete_in_prompt", "none")
    assert (m["num_layers"], m["num_kv_heads"], m["head_dim"], m["prefix_len"]) == (2, 1, 16, 176)
    assert m["dim_groups"] == {"position": [0, 1, 2], "rotation": [3, 4, 5], "gripper": [6]}
    norm = m["normalization"]
    assert norm["mode"] == "quantile"
    assert norm["actions"] == {"q01": [-1.0] * 7, "q99": [1.0] * 7}
    assert norm["state"] == {"q01": [-1.0] * 8, "q99": [1.0] * 8}


def test_checksums_match_files(tiny_bundle):
    files = load_manifest(tiny_bundle)["files"]
    for part in ("prefix", "expert"):
        with open(os.path.join(tiny_bundle, files[part]["path"]), "rb") as f:
            assert hashlib.sha256(f.read()).hexdigest() == files[part]["sha256"]


def test_validate_manifest_catches_tampering(tiny_bundle, tmp_path):
    m = load_manifest(tiny_bundle)
    broken = json.loads(json.dumps(m))
    broken["files"]["expert"]["sha256"] = "0" * 64
    with pytest.raises(ValueError, match="files.expert.sha256"):
        validate_manifest(broken, tiny_bundle)
    del broken["head_dim"]
    with pytest.raises(ValueError, match="head_dim"):
        validate_manifest(broken)


def test_torchscript_int_attributes(tiny_bundle):
    m = load_manifest(tiny_bundle)
    prefix, expert = _load(tiny_bundle, "prefix"), _load(tiny_bundle, "expert")
    assert (prefix.num_layers, prefix.head_dim, prefix.prefix_len) == (m["num_layers"], m["head_dim"], m["prefix_len"])
    assert (prefix.image_size, prefix.num_cameras, prefix.max_tokens) == (
        m["image_size"], len(m["cameras"]), m["max_tokens"])
    assert (expert.num_layers, expert.head_dim, expert.prefix_len) == (m["num_layers"], m["head_dim"], m["prefix_len"])
    assert (expert.horizon, expert.action_dim) == (m["horizon"], m["action_dim"])


def test_round_trip_matches_eager(tiny_bundle, tiny_policy, tiny_inputs):
    K, V, mask = PrefixModule(tiny_policy)(*_prefix_args(tiny_inputs))
    Ks, Vs, masks = _load(tiny_bundle, "prefix")(*_prefix_args(tiny_inputs))
    assert torch.equal(mask, masks)
    assert (Ks - K).abs().max() <= 1e-6 and (Vs - V).abs().max() <= 1e-6
    x, t = tiny_inputs["x_t"], tiny_inputs["t"]
    v = ExpertModule(tiny_policy)(x, t, K, V, mask)
    vs = _load(tiny_bundle, "expert")(x, t, K, V, mask)
    assert vs.shape == x.shape and vs.dtype == torch.float32
    assert (vs - v).abs().max() <= 1e-6


def test_cached_conditioning_gives_the_same_velocity(tiny_bundle, tiny_inputs):
    # The server computes conditioning(t) once per denoising time and reuses it; that must be
    # exactly forward(), per row and broadcast from one row over a batch sharing its time.
    K, V, mask = _load(tiny_bundle, "prefix")(*_prefix_args(tiny_inputs))
    expert = _load(tiny_bundle, "expert")
    x, t = tiny_inputs["x_t"], tiny_inputs["t"]
    mods = expert.conditioning(t)
    assert mods.shape == (2 * expert.num_layers + 1, x.shape[0], mods.shape[2]) and mods.dtype == torch.float32
    assert torch.equal(expert.velocity_conditioned(x, t, mods, K, V, mask), expert(x, t, K, V, mask))
    same_t = torch.full_like(t, 0.7)
    one = expert.conditioning(same_t[:1])
    assert torch.equal(expert.velocity_conditioned(x, same_t, one, K, V, mask), expert(x, same_t, K, V, mask))
    with pytest.raises(Exception, match="modulations"):
        expert.velocity_conditioned(x, t, mods[1:], K, V, mask)


def test_scripted_expert_is_differentiable_and_read_only(tiny_bundle, tiny_inputs):
    K, V, mask = _load(tiny_bundle, "prefix")(*_prefix_args(tiny_inputs))
    K0, V0 = K.clone(), V.clone()
    expert = _load(tiny_bundle, "expert")
    assert not any(p.requires_grad for p in expert.parameters())
    x = tiny_inputs["x_t"].clone().requires_grad_(True)
    v = expert(x, tiny_inputs["t"], K, V, mask)
    (grad,) = torch.autograd.grad(v.square().sum(), x)
    assert grad.abs().sum() > 0
    assert torch.equal(K, K0) and torch.equal(V, V0)


def test_expert_only_bundle(bundle_factory, tiny_bundle, tiny_inputs):
    bundle = bundle_factory(parts="expert")
    m = load_manifest(bundle)
    validate_manifest(m, bundle)
    assert m["files"]["prefix"] is None and not os.path.exists(os.path.join(bundle, "prefix.pt"))
    assert m["param_count"]["prefix"] == 0
    assert m["param_count"]["expert"] == load_manifest(tiny_bundle)["param_count"]["expert"]
    K, V, mask = _load(tiny_bundle, "prefix")(*_prefix_args(tiny_inputs))
    x, t = tiny_inputs["x_t"], tiny_inputs["t"]
    assert torch.equal(_load(bundle, "expert")(x, t, K, V, mask), _load(tiny_bundle, "expert")(x, t, K, V, mask))


def test_fault_raise_bundle(bundle_factory, tiny_inputs):
    bundle = bundle_factory(fault="raise")
    m = load_manifest(bundle)
    validate_manifest(m, bundle)
    assert m["name"].endswith("fault-raise")
    K, V, mask = _load(bundle, "prefix")(*_prefix_args(tiny_inputs))  # prefix still works
    expert = _load(bundle, "expert")
    assert expert.horizon == 50
    with pytest.raises(Exception, match="injected fault"):
        expert(tiny_inputs["x_t"], tiny_inputs["t"], K, V, mask)
    mods = expert.conditioning(tiny_inputs["t"])
    with pytest.raises(Exception, match="injected fault"):
        expert.velocity_conditioned(tiny_inputs["x_t"], tiny_inputs["t"], mods, K, V, mask)


def test_fault_bad_shape_bundle(bundle_factory, tiny_inputs):
    bundle = bundle_factory(fault="bad-shape")
    validate_manifest(load_manifest(bundle), bundle)
    K, V, mask = _load(bundle, "prefix")(*_prefix_args(tiny_inputs))
    expert = _load(bundle, "expert")
    v = expert(tiny_inputs["x_t"], tiny_inputs["t"], K, V, mask)
    assert v.shape == (3, 49, 32)
    mods = expert.conditioning(tiny_inputs["t"])
    assert expert.velocity_conditioned(tiny_inputs["x_t"], tiny_inputs["t"], mods, K, V, mask).shape == (3, 49, 32)


def test_cli_writes_byte_identical_bundles(tmp_path):
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        proc = subprocess.run(
            [sys.executable, "-m", "seam_export.export", "--config", "tiny", "--seed", "5", "--out", str(out),
             "--parts", "expert"],
            cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        assert "[export]" in proc.stdout
    ma, mb = (load_manifest(str(o)) for o in outs)
    assert ma["files"] == mb["files"] and ma["seed"] == 5
    bad = subprocess.run([sys.executable, "-m", "seam_export.export", "--config", "nope", "--seed", "1",
                          "--out", str(tmp_path / "c")], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
