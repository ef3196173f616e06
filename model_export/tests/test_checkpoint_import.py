"""checkpoint_import: synthetic openpi / LeRobot checkpoints -> bundles that compute what the writer did.

Every checkpoint here is the tiny config, written by seam_export.synthetic_checkpoint.
"""

import inspect
import json
import os
import subprocess
import sys

import pytest
import torch

from seam_export.checkpoint_import import (
    EMBED_KEY,
    LM_HEAD_KEY,
    CheckpointImportError,
    apply_profile,
    canonical_name,
    detect_layout,
    expected_shapes,
    import_checkpoint,
    load_profile,
    plan_keys,
)
from seam_export.checkpoint_import import main as cli_main
from seam_export.config import CONFIGS
from seam_export.expert import ExpertModule
from seam_export.export import write_bundle
from seam_export.manifest import load_manifest, sha256_file, validate_manifest
from seam_export.pi05 import Pi05Policy
from seam_export.prefix import PrefixModule
from seam_export.prompt import QuantileNormalizer, clean_prompt, prompt_text
from seam_export.safetensors_io import load_file, save_file
from seam_export.synthetic_checkpoint import (
    EXPERT_LM_HEAD_KEY,
    write_synthetic_checkpoint,
)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TOLERANCE = 1e-5
SEED = 5
# A profile with the tiny config's own horizon, so the writer's ExpertModule is the oracle.
SAME_AS_TINY = {
    "name": "tiny-native",
    "cameras": [
        {"slot": "base_0_rgb", "source": "top"},
        {"slot": "left_wrist_0_rgb", "source": "wrist"},
        {"slot": "right_wrist_0_rgb", "source": None},
    ],
    "real_action_dim": 7,
    "state_dim": 8,
    "horizon": 50,
    "default_execute_steps": 10,
    "dim_groups": {"position": [0, 1, 2], "gripper": [6]},
}


def _quiet(_msg):
    pass


@pytest.fixture(scope="module")
def native_profile(tmp_path_factory):
    path = tmp_path_factory.mktemp("profile") / "tiny-native.json"
    path.write_text(json.dumps(SAME_AS_TINY))
    return str(path)


@pytest.fixture(scope="module")
def openpi_ckpt(tmp_path_factory):
    return write_synthetic_checkpoint(str(tmp_path_factory.mktemp("ckpt_openpi")), seed=SEED)


def _import(ckpt, out, profile="libero", **kwargs):
    kwargs.setdefault("log", _quiet)
    return import_checkpoint(ckpt.directory, ckpt.asset_id, ckpt.tokenizer, profile, str(out), **kwargs)


def _max_diff_to_writer(bundle, writer, inputs):
    """Largest |bundle - writer| over K, V (prefix.pt) and the velocity (expert.pt)."""
    args = (inputs["images"], inputs["image_mask"], inputs["tokens"], inputs["token_mask"])
    prefix = torch.jit.load(os.path.join(bundle, "prefix.pt"))
    expert = torch.jit.load(os.path.join(bundle, "expert.pt"))
    with torch.no_grad():
        K, V, mask = prefix(*args)
        K0, V0, mask0 = PrefixModule(writer)(*args)
        assert torch.equal(mask, mask0)
        v = expert(inputs["x_t"], inputs["t"], K, V, mask)
        v0 = ExpertModule(writer)(inputs["x_t"], inputs["t"], K0, V0, mask0)
    return max((K - K0).abs().max().item(), (V - V0).abs().max().item(), (v - v0).abs().max().item())


def _rewrite(ckpt, edit):
    """Apply ``edit(tensors)`` to the checkpoint's model.safetensors in place."""
    tensors = load_file(ckpt.weights)
    edit(tensors)
    save_file(tensors, ckpt.weights)


# ----------------------------------------------------------------------------- key mapping


@pytest.mark.parametrize("name", ["tiny", "bifurcation"])
def test_expected_shapes_equal_the_built_policy(name):
    cfg = CONFIGS[name]
    built = {k: tuple(v.shape) for k, v in Pi05Policy(cfg).state_dict().items() if k != LM_HEAD_KEY}
    assert dict(expected_shapes(cfg)) == built


def test_layout_detection_and_legacy_names():
    pg = "paligemma_with_expert.paligemma."
    assert detect_layout(["action_in_proj.weight", EMBED_KEY]) == "openpi"
    assert detect_layout(["model.action_in_proj.weight"]) == "lerobot"
    assert detect_layout([pg + "language_model.model.norm.weight"]) == "lerobot"
    assert canonical_name("model." + EMBED_KEY, "lerobot") == EMBED_KEY
    assert canonical_name("model." + pg + "language_model.model.layers.3.mlp.up_proj.weight", "lerobot") == (
        pg + "model.language_model.layers.3.mlp.up_proj.weight")
    assert canonical_name(pg + "language_model.lm_head.weight", "lerobot") == LM_HEAD_KEY
    assert canonical_name("model." + pg + "vision_tower.vision_model.post_layernorm.bias", "lerobot") == (
        pg + "model.vision_tower.vision_model.post_layernorm.bias")
    assert canonical_name(pg + "multi_modal_projector.linear.weight", "lerobot") == (
        pg + "model.multi_modal_projector.linear.weight")
    assert canonical_name("model.action_time_mlp_in.bias", "lerobot") == "time_mlp_in.bias"
    assert canonical_name("model.action_in_proj.weight", "openpi") == "model.action_in_proj.weight"


def test_real_pi05_shapes_infer_the_pi05_config():
    infos = {k: (shape, "BF16") for k, shape in expected_shapes(CONFIGS["pi05"]).items()}
    plan = plan_keys(infos)
    assert plan.cfg.name == "pi05" and plan.report.errors(strict=True) == []
    assert plan.report.dtypes == {"BF16": len(infos)}
    tiny = {k: (shape, "F32") for k, shape in expected_shapes(CONFIGS["tiny"]).items()}
    assert plan_keys(tiny).cfg.name == "tiny"
    del tiny[EMBED_KEY]
    with pytest.raises(CheckpointImportError, match=r"match no known config \(.*\); pass --config NAME"):
        plan_keys(tiny)


def test_two_keys_mapping_onto_one_is_an_error():
    pg = "paligemma_with_expert.paligemma."
    infos = {
        "model." + pg + "model.language_model.norm.weight": ((64,), "F32"),
        "model." + pg + "language_model.model.norm.weight": ((64,), "F32"),
    }
    with pytest.raises(CheckpointImportError, match="both map to"):
        plan_keys(infos, config="tiny")


# ----------------------------------------------------------------------------- numerics


def test_openpi_import_matches_the_writer(openpi_ckpt, native_profile, tiny_inputs, tmp_path):
    manifest, report = _import(openpi_ckpt, tmp_path / "b", profile=native_profile)
    assert report.layout == "openpi" and report.config == "tiny" and report.lm_head == "absent"
    assert report.missing == report.unexpected == report.wrong_shape == []
    validate_manifest(manifest, str(tmp_path / "b"))
    assert _max_diff_to_writer(str(tmp_path / "b"), openpi_ckpt.policy, tiny_inputs) <= TOLERANCE


@pytest.mark.parametrize("legacy_names", [False, True])
def test_lerobot_import_matches_the_writer(legacy_names, native_profile, tiny_inputs, tmp_path):
    ckpt = write_synthetic_checkpoint(
        str(tmp_path / "ckpt"), seed=SEED, layout="lerobot", legacy_names=legacy_names, lm_head="copy",
        tokenizer=False)
    ckpt.tokenizer = _shared_tokenizer(tmp_path)
    _, report = _import(ckpt, tmp_path / "b", profile=native_profile, layout="auto")
    assert report.layout == "lerobot" and report.lm_head == "tied"
    assert report.renamed == len(load_file(ckpt.weights))  # every key had the model. prefix
    assert _max_diff_to_writer(str(tmp_path / "b"), ckpt.policy, tiny_inputs) <= TOLERANCE


def _shared_tokenizer(tmp_path):
    from seam_export.synthetic_checkpoint import train_sentencepiece

    return train_sentencepiece(str(tmp_path / "sp.model"), 384, SEED)


def test_lm_head_alone_becomes_embed_tokens(native_profile, tiny_inputs, tmp_path):
    ckpt = write_synthetic_checkpoint(str(tmp_path / "ckpt"), seed=SEED, lm_head="only")
    assert EMBED_KEY not in load_file(ckpt.weights)
    _, report = _import(ckpt, tmp_path / "b", profile=native_profile, strict=True)
    assert report.lm_head == "used-as-embed_tokens" and report.missing == []
    assert _max_diff_to_writer(str(tmp_path / "b"), ckpt.policy, tiny_inputs) <= TOLERANCE


def test_libero_profile_bundle_matches_a_reconfigured_writer(openpi_ckpt, tiny_inputs, tmp_path):
    manifest, _ = _import(openpi_ckpt, tmp_path / "b", profile="libero")
    profile = load_profile("libero")
    cfg = apply_profile(CONFIGS["tiny"], profile)
    reference = Pi05Policy(cfg).eval()
    reference.load_state_dict(openpi_ckpt.policy.state_dict())  # torch's own loader, not ours
    inputs = dict(tiny_inputs, x_t=tiny_inputs["x_t"][:, :10])
    assert _max_diff_to_writer(str(tmp_path / "b"), reference, inputs) <= TOLERANCE
    assert (manifest["horizon"], manifest["default_execute_steps"], manifest["real_action_dim"]) == (10, 5, 7)
    assert manifest["state_dim"] == 8 and manifest["name"] == "pi05-tiny-libero"
    assert manifest["cameras"] == ["base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"]
    assert manifest["camera_sources"] == {
        "base_0_rgb": "observation/image", "left_wrist_0_rgb": "observation/wrist_image", "right_wrist_0_rgb": None}
    assert manifest["dim_groups"] == {"position": [0, 1, 2], "gripper": [6]}
    assert manifest["source"]["layout"] == "openpi" and manifest["source"]["profile"] == "libero"


def test_droid_profile_fields():
    cfg = apply_profile(CONFIGS["pi05"], load_profile("droid"))
    assert (cfg.horizon, cfg.default_execute_steps, cfg.real_action_dim, cfg.state_dim) == (15, 8, 8, 8)
    assert cfg.dim_groups == {"position": [0, 1, 2], "gripper": [7]}
    assert cfg.prefix_len == 3 * 256 + 200


def test_bf16_checkpoint_imports_as_its_rounded_weights(native_profile, tiny_inputs, tmp_path):
    ckpt = write_synthetic_checkpoint(str(tmp_path / "ckpt"), seed=SEED, dtype="bfloat16")
    _, report = _import(ckpt, tmp_path / "b", profile=native_profile)
    assert report.dtypes.get("BF16", 0) > 0 and report.dtypes.get("F32", 0) > 0  # mixed, as openpi
    rounded = Pi05Policy(CONFIGS["tiny"]).eval()
    rounded.load_state_dict({k: v.to(torch.float32) for k, v in load_file(ckpt.weights).items()}, strict=False)
    rounded.paligemma_with_expert.paligemma.lm_head.weight = (
        rounded.paligemma_with_expert.paligemma.model.language_model.embed_tokens.weight)
    assert _max_diff_to_writer(str(tmp_path / "b"), rounded, tiny_inputs) <= TOLERANCE
    # and it is not the fp32 writer: the checkpoint really held bf16 values
    assert _max_diff_to_writer(str(tmp_path / "b"), ckpt.policy, tiny_inputs) > TOLERANCE


def test_bf16_bundle(openpi_ckpt, native_profile, tiny_inputs, tmp_path):
    if "dtype" not in inspect.signature(write_bundle).parameters:
        pytest.skip("export.write_bundle has no dtype keyword yet (the lead engineer is adding it)")
    manifest, _ = _import(openpi_ckpt, tmp_path / "b", profile=native_profile, dtype="bfloat16")
    assert manifest["dtype"] == "bfloat16"
    validate_manifest(manifest, str(tmp_path / "b"))
    diff = _max_diff_to_writer(str(tmp_path / "b"), openpi_ckpt.policy, tiny_inputs)
    assert TOLERANCE < diff < 0.1  # bf16 weights: close to fp32, not equal


# ----------------------------------------------------------------------------- key problems


def test_missing_key_is_reported_by_name(openpi_ckpt, tmp_path):
    ckpt = write_synthetic_checkpoint(str(tmp_path / "ckpt"), seed=SEED, tokenizer=False)
    ckpt.tokenizer = openpi_ckpt.tokenizer
    gone = "paligemma_with_expert.gemma_expert.model.layers.1.mlp.up_proj.weight"
    _rewrite(ckpt, lambda t: t.pop(gone))
    for strict in (False, True):
        with pytest.raises(CheckpointImportError, match=f"missing key {gone}"):
            _import(ckpt, tmp_path / "b", strict=strict, config="tiny")
    assert not os.path.exists(tmp_path / "b" / "manifest.json")
    infos = {k: (tuple(v.shape), "F32") for k, v in load_file(ckpt.weights).items()}
    report = plan_keys(infos, config="tiny").report
    assert report.missing == [gone] and gone in report.format()


def test_unexpected_key_fails_only_when_strict(openpi_ckpt, tmp_path):
    ckpt = write_synthetic_checkpoint(str(tmp_path / "ckpt"), seed=SEED, tokenizer=False, expert_lm_head=True)
    ckpt.tokenizer = openpi_ckpt.tokenizer
    _rewrite(ckpt, lambda t: t.update({"state_proj.weight": torch.zeros(32, 32)}))
    with pytest.raises(CheckpointImportError, match=r"--strict.*unexpected key state_proj.weight"):
        _import(ckpt, tmp_path / "strict", strict=True)
    manifest, report = _import(ckpt, tmp_path / "lenient")
    assert report.unexpected == ["state_proj.weight"]
    assert report.ignored == [EXPERT_LM_HEAD_KEY]  # known-unused: neither fails nor counts as unexpected
    assert any("unexpected" in w for w in report.warnings)
    validate_manifest(manifest, str(tmp_path / "lenient"))


def test_wrong_shape_is_reported_by_name(openpi_ckpt, tmp_path):
    ckpt = write_synthetic_checkpoint(str(tmp_path / "ckpt"), seed=SEED, tokenizer=False)
    ckpt.tokenizer = openpi_ckpt.tokenizer
    key = "action_out_proj.weight"
    _rewrite(ckpt, lambda t: t.update({key: torch.zeros(8, 32)}))
    want = rf"wrong shape {key}: checkpoint \[8, 32\], config needs \[32, 32\]"
    with pytest.raises(CheckpointImportError, match=want):
        _import(ckpt, tmp_path / "b", config="tiny")
    # the wrong config for a checkpoint names every mismatch too
    with pytest.raises(CheckpointImportError, match=rf"wrong shape .*{EMBED_KEY}: checkpoint \[512, 64\]"):
        _import(openpi_ckpt, tmp_path / "c", config="bifurcation")


def test_lm_head_mismatch_strict_vs_lenient(openpi_ckpt, native_profile, tiny_inputs, tmp_path):
    ckpt = write_synthetic_checkpoint(str(tmp_path / "ckpt"), seed=SEED, lm_head="copy", tokenizer=False)
    ckpt.tokenizer = openpi_ckpt.tokenizer
    _rewrite(ckpt, lambda t: t[LM_HEAD_KEY].add_(1.0))
    with pytest.raises(CheckpointImportError, match=rf"--strict: {LM_HEAD_KEY} differs"):
        _import(ckpt, tmp_path / "strict", profile=native_profile, strict=True)
    _, report = _import(ckpt, tmp_path / "lenient", profile=native_profile)
    assert report.lm_head == "mismatch" and any(LM_HEAD_KEY in w for w in report.warnings)
    # embed_tokens (not the head) fed the prefix
    assert _max_diff_to_writer(str(tmp_path / "lenient"), ckpt.policy, tiny_inputs) <= TOLERANCE


# ----------------------------------------------------------------------------- norm stats


def _norm_json(ckpt):
    with open(ckpt.norm_stats) as f:
        return json.load(f)["norm_stats"]


def test_quantile_stats_cut_to_the_profile(openpi_ckpt, tmp_path):
    manifest, _ = _import(openpi_ckpt, tmp_path / "libero", profile="libero")
    stats = _norm_json(openpi_ckpt)
    assert len(stats["actions"]["q01"]) == 32 and len(stats["state"]["q01"]) == 10
    norm = manifest["normalization"]
    assert norm == {
        "mode": "quantile",
        "state": {"q01": stats["state"]["q01"][:8], "q99": stats["state"]["q99"][:8]},
        "actions": {"q01": stats["actions"]["q01"][:7], "q99": stats["actions"]["q99"][:7]},
    }
    droid, _ = _import(openpi_ckpt, tmp_path / "droid", profile="droid")
    assert droid["normalization"]["actions"]["q99"] == stats["actions"]["q99"][:8]


def test_mean_std_stats(openpi_ckpt, tmp_path):
    manifest, _ = _import(openpi_ckpt, tmp_path / "b", norm="mean_std")
    stats = _norm_json(openpi_ckpt)
    assert manifest["normalization"] == {
        "mode": "mean_std",
        "state": {"mean": stats["state"]["mean"][:8], "std": stats["state"]["std"][:8]},
        "actions": {"mean": stats["actions"]["mean"][:7], "std": stats["actions"]["std"][:7]},
    }
    validate_manifest(manifest, str(tmp_path / "b"))
    broken = json.loads(json.dumps(manifest))
    broken["normalization"]["actions"]["std"][0] = -1.0
    with pytest.raises(ValueError, match="normalization.actions.std"):
        validate_manifest(broken)
    broken["normalization"]["actions"].pop("std")
    with pytest.raises(ValueError, match="normalization.actions.std must have 7 entries"):
        validate_manifest(broken)


def test_short_or_missing_stats_are_named(openpi_ckpt, tmp_path):
    ckpt = write_synthetic_checkpoint(str(tmp_path / "ckpt"), seed=SEED, tokenizer=False)
    ckpt.tokenizer = openpi_ckpt.tokenizer
    doc = {"norm_stats": _norm_json(ckpt)}
    doc["norm_stats"]["actions"]["q01"] = doc["norm_stats"]["actions"]["q01"][:5]
    doc["norm_stats"]["state"].pop("std")
    with open(ckpt.norm_stats, "w") as f:
        json.dump(doc, f)
    with pytest.raises(CheckpointImportError, match=r"norm_stats.actions.q01 has 5 entries but the profile needs 7"):
        _import(ckpt, tmp_path / "b")
    with pytest.raises(CheckpointImportError, match=r"norm_stats.state.std is missing"):
        _import(ckpt, tmp_path / "b", norm="mean_std")
    with pytest.raises(CheckpointImportError, match=r"no norm stats at .*assets/nope/norm_stats.json.*\['synthetic'\]"):
        import_checkpoint(ckpt.directory, "nope", ckpt.tokenizer, "libero", str(tmp_path / "b"), log=_quiet)


# ----------------------------------------------------------------------------- tokenizer


def test_tokenizer_copied_with_checksum(openpi_ckpt, tmp_path):
    bundle = tmp_path / "b"
    manifest, _ = _import(openpi_ckpt, bundle)
    entry = manifest["tokenizer"]
    assert entry["type"] == "sentencepiece" and entry["path"] == "tokenizer.model"
    assert entry["sha256"] == sha256_file(openpi_ckpt.tokenizer) == sha256_file(str(bundle / "tokenizer.model"))
    assert load_manifest(str(bundle)) == manifest
    validate_manifest(manifest, str(bundle))
    with open(bundle / "tokenizer.model", "ab") as f:
        f.write(b"x")
    with pytest.raises(ValueError, match="tokenizer.sha256 does not match"):
        validate_manifest(manifest, str(bundle))


def test_tokenizer_is_required_and_checked(openpi_ckpt, tmp_path):
    with pytest.raises(CheckpointImportError, match="--tokenizer is required"):
        import_checkpoint(openpi_ckpt.directory, "synthetic", None, "libero", str(tmp_path / "b"), log=_quiet)
    junk = tmp_path / "junk.model"
    junk.write_bytes(b"not a model")
    with pytest.raises(CheckpointImportError, match="not a SentencePiece model"):
        import_checkpoint(openpi_ckpt.directory, "synthetic", str(junk), "libero", str(tmp_path / "b"), log=_quiet)


def test_prompt_with_discretized_state_through_sentencepiece(openpi_ckpt, tmp_path):
    sentencepiece = pytest.importorskip("sentencepiece")
    manifest, _ = _import(openpi_ckpt, tmp_path / "b")
    sp = sentencepiece.SentencePieceProcessor()
    sp.Load(str(tmp_path / "b" / "tokenizer.model"))
    norm = manifest["normalization"]["state"]
    raw_state = [(lo + hi) / 2 for lo, hi in zip(norm["q01"], norm["q99"])]
    raw_state[0] = norm["q99"][0]  # normalizes to about +1 (bin 255)
    normalized = QuantileNormalizer(norm["q01"], norm["q99"]).normalize(raw_state)
    text = prompt_text(clean_prompt("  pick_up the bowl\n"), normalized)
    assert text.startswith("Task: pick up the bowl, State: 255 127") and text.endswith(";\nAction: ")
    ids = [sp.bos_id()] + sp.encode(text)
    assert ids[0] == sp.bos_id() == 2  # PaliGemma's BOS id, not the byte tokenizer's 1
    assert sp.unk_id() not in ids and max(ids) < CONFIGS["tiny"].lm.vocab_size
    assert sp.decode(ids[1:]) == text
    assert len(ids) <= manifest["max_tokens"]


# ----------------------------------------------------------------------------- CLI


def test_cli_round_trip_and_bad_input(tmp_path, capsys):
    env = dict(os.environ, PYTHONHASHSEED="0")
    run = lambda *args: subprocess.run(  # noqa: E731
        [sys.executable, "-m", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    ckpt = tmp_path / "ckpt"
    made = run("seam_export.synthetic_checkpoint", "--out", str(ckpt), "--layout", "lerobot", "--legacy-names",
               "--dtype", "bfloat16", "--asset-id", "libero", "--seed", "3")
    assert made.returncode == 0, made.stderr
    ok = run("seam_export.import_checkpoint", "--checkpoint", str(ckpt), "--asset-id", "libero",
             "--tokenizer", str(ckpt / "tokenizer.model"), "--profile", "libero", "--out", str(tmp_path / "b"))
    assert ok.returncode == 0, ok.stderr
    assert "[import] load" in ok.stdout and "layout lerobot" in ok.stdout
    validate_manifest(load_manifest(str(tmp_path / "b")), str(tmp_path / "b"))
    # bad input: exit status 2 and the reason on stderr (in-process: a third interpreter is slow)
    capsys.readouterr()
    rc = cli_main(["--checkpoint", str(ckpt), "--asset-id", "libero", "--profile", "libero", "--out", str(tmp_path / "c")])
    assert rc == 2 and "--tokenizer is required" in capsys.readouterr().err
    rc = cli_main(["--checkpoint", str(tmp_path / "nowhere"), "--asset-id", "libero", "--tokenizer",
                   str(ckpt / "tokenizer.model"), "--profile", "libero", "--out", str(tmp_path / "c")])
    assert rc == 2 and "does not exist" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "c" / "manifest.json")


def test_built_in_profiles_are_valid():
    for name in ("libero", "droid"):
        profile = load_profile(name)
        assert [c["slot"] for c in profile["cameras"]] == ["base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"]
        assert profile["cameras"][2]["source"] is None
        assert profile["dim_groups"]["gripper"] == [profile["real_action_dim"] - 1]
    with pytest.raises(CheckpointImportError, match="built-in profiles: .*'droid', 'libero'"):
        load_profile("aloha")


def test_profile_errors_are_named(tmp_path):
    bad = dict(SAME_AS_TINY, dim_groups={"gripper": [7]})
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(CheckpointImportError, match=r"dim_groups\['gripper'\]"):
        load_profile(str(path))
    too_wide = dict(SAME_AS_TINY, real_action_dim=40, dim_groups={})
    path.write_text(json.dumps(too_wide))
    with pytest.raises(CheckpointImportError, match="real_action_dim 40 exceeds the model's action_dim 32"):
        apply_profile(CONFIGS["tiny"], load_profile(str(path)))
