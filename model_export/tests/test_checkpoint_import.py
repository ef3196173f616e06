"""checkpoint_import: synthetic openpi / LeRobot checkpoints -> bundles that compute what the writer did.

Every checkpoint here is the tiny config, written by seam_export.synthetic_checkpoint: "plain"
(our minimal layout) and upstream's exact on-disk formats (openpi's converter output, a
lerobot-train directory, lerobot/pi05_base).
"""

import dataclasses
import inspect
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from seam_export.checkpoint_import import (
    EMBED_KEY,
    LM_HEAD_KEY,
    CheckpointImportError,
    SourceInfo,
    apply_profile,
    canonical_name,
    check_source_config,
    detect_layout,
    detect_source,
    expected_shapes,
    import_checkpoint,
    load_profile,
    plan_keys,
    resolve_state_input,
)
from seam_export.checkpoint_import import main as cli_main
from seam_export.config import CONFIGS
from seam_export.expert import ExpertModule
from seam_export.export import write_bundle
from seam_export.manifest import load_manifest, sha256_file, validate_manifest
from seam_export.pi05 import Pi05Policy
from seam_export.prefix import PrefixModule
from seam_export.prompt import QuantileNormalizer, clean_prompt, prompt_text
from seam_export.safetensors_io import SafetensorsFile, load_file, save_file
from seam_export.synthetic_checkpoint import (
    EXPERT_LM_HEAD_KEY,
    synthetic_norm_stats,
    write_synthetic_checkpoint,
    write_upstream_checkpoint,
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
    # A plain checkpoint says nothing about its state input: these tests put it in the prompt.
    kwargs.setdefault("state_input", "prompt")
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
    assert report.layout == "openpi" and report.config == "tiny" and report.lm_head == "used-as-embed_tokens"
    assert report.source == "unknown"  # no config.json, processors or metadata.pt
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
    assert manifest["robot_profile"] == "libero", "openpi clients of this bundle send LIBERO's keys"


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
    # (the writer keeps only the tied head, upstream's choice, so the head's name is reported)
    with pytest.raises(CheckpointImportError, match=rf"wrong shape .*{LM_HEAD_KEY}: checkpoint \[512, 64\]"):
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
    with pytest.raises(CheckpointImportError,
                       match=r"looked at: .*assets/nope/norm_stats.json \(asset ids under .*assets: \['synthetic'\]\)"):
        import_checkpoint(ckpt.directory, "nope", ckpt.tokenizer, "libero", str(tmp_path / "b"), log=_quiet,
                          state_input="prompt")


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
        import_checkpoint(openpi_ckpt.directory, "synthetic", str(junk), "libero", str(tmp_path / "b"), log=_quiet,
                          state_input="prompt")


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
    ok = run("seam_export.import_checkpoint", "--checkpoint", str(ckpt), "--tokenizer", str(ckpt / "tokenizer.model"),
             "--profile", "libero", "--state-input", "prompt", "--horizon", "12", "--out", str(tmp_path / "b"))
    assert ok.returncode == 0, ok.stderr
    assert "[import] load" in ok.stdout and "layout lerobot" in ok.stdout
    assert "import: state input discrete_in_prompt (--state-input prompt)" in ok.stdout
    assert "import: horizon H 12 (--horizon)" in ok.stdout  # and the only assets/ entry was found
    manifest = load_manifest(str(tmp_path / "b"))
    assert manifest["horizon"] == 12 and manifest["source"]["asset_id"] == "libero"
    validate_manifest(load_manifest(str(tmp_path / "b")), str(tmp_path / "b"))
    # bad input: exit status 2 and the reason on stderr (in-process: a third interpreter is slow)
    capsys.readouterr()
    rc = cli_main(["--checkpoint", str(ckpt), "--asset-id", "libero", "--profile", "libero", "--out", str(tmp_path / "c")])
    assert rc == 2 and "--tokenizer is required" in capsys.readouterr().err
    rc = cli_main(["--checkpoint", str(tmp_path / "nowhere"), "--asset-id", "libero", "--tokenizer",
                   str(ckpt / "tokenizer.model"), "--profile", "libero", "--out", str(tmp_path / "c")])
    assert rc == 2 and "does not exist" in capsys.readouterr().err
    rc = cli_main(["--checkpoint", str(ckpt), "--tokenizer", str(ckpt / "tokenizer.model"), "--profile", "libero",
                   "--out", str(tmp_path / "c")])  # a plain directory cannot say its state input
    err = capsys.readouterr().err
    assert rc == 2 and "cannot tell the state input" in err and "--state-input prompt" in err
    assert not os.path.exists(tmp_path / "c" / "manifest.json")


def test_built_in_profiles_are_valid():
    for name in ("libero", "droid"):
        profile = load_profile(name)
        assert [c["slot"] for c in profile["cameras"]] == ["base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb"]
        assert profile["cameras"][2]["source"] is None
        assert profile["dim_groups"]["gripper"] == [profile["real_action_dim"] - 1]
    assert load_profile("libero")["openpi_config"] == "pi05_libero"
    assert load_profile("droid")["openpi_config"] == "pi05_droid"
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


# ----------------------------------------------------------------------------- upstream formats


LIBERO_ASSET = "physical-intelligence/libero"


@pytest.fixture(scope="module")
def shared_tokenizer(tmp_path_factory):
    from seam_export.synthetic_checkpoint import train_sentencepiece

    return train_sentencepiece(str(tmp_path_factory.mktemp("sp") / "sp.model"), 384, SEED)


def _upstream(tmp_path, fmt, name="ckpt", **kwargs):
    return write_upstream_checkpoint(str(tmp_path / name), fmt, seed=SEED, **kwargs)


def _import_upstream(ckpt, tokenizer, out, profile="libero", asset_id=None, **kwargs):
    kwargs.setdefault("log", _quiet)
    return import_checkpoint(ckpt.directory, asset_id, tokenizer, profile, str(out), **kwargs)


def _policy_from_file(weights, manifest):
    """The weights exactly as the file holds them (bf16 rounded to float32), loaded by torch's
    own load_state_dict into a policy shaped like the bundle; the renames are the writer's."""
    cfg = dataclasses.replace(
        CONFIGS["tiny"], horizon=manifest["horizon"], default_execute_steps=manifest["default_execute_steps"],
        real_action_dim=manifest["real_action_dim"], state_dim=manifest["state_dim"], dim_groups=manifest["dim_groups"],
        max_tokens=manifest["max_tokens"])
    state = {}
    for name, tensor in load_file(weights).items():
        name = name[len("model."):] if name.startswith("model.") else name
        if name == EXPERT_LM_HEAD_KEY:
            continue
        state[EMBED_KEY if name == LM_HEAD_KEY else name] = tensor.to(torch.float32)
    policy = Pi05Policy(cfg).eval()
    missing, unexpected = policy.load_state_dict(state, strict=False)
    assert unexpected == [] and set(missing) <= {LM_HEAD_KEY}  # the tied head follows embed_tokens
    return policy


def _inputs_for(inputs, horizon):
    return dict(inputs, x_t=torch.cat([inputs["x_t"]] * 2, dim=1)[:, :horizon])


def test_writer_keeps_the_lm_head_as_upstream_does(tmp_path):
    plain = load_file(write_synthetic_checkpoint(str(tmp_path / "plain"), seed=SEED, tokenizer=False).weights)
    assert LM_HEAD_KEY in plain and EMBED_KEY not in plain
    infos = {}
    for fmt in ("openpi-converted", "lerobot-train", "lerobot-base"):
        ckpt = _upstream(tmp_path, fmt, name=fmt)
        with SafetensorsFile(ckpt.weights) as f:
            infos[fmt] = {n: f.info(n).dtype for n in f.names()}
            assert f.metadata == {"format": "pt"}  # safetensors' save_model
    converted, trained, base = infos["openpi-converted"], infos["lerobot-train"], infos["lerobot-base"]
    assert set(converted.values()) == {"BF16"}  # the converter's model.to(torch.bfloat16)
    assert LM_HEAD_KEY in converted and EMBED_KEY not in converted and EXPERT_LM_HEAD_KEY in converted
    assert all(n.startswith("model.") for n in trained) and set(trained.values()) == {"F32"}
    assert "model." + LM_HEAD_KEY in trained and "model." + EMBED_KEY not in trained
    assert set(base) == set(converted)  # bare names
    assert base[VISION_KEY] == "F32" and base[LM_HEAD_KEY] == "BF16"  # LeRobot's mixed precision
    assert base["action_in_proj.weight"] == "BF16"  # unlike openpi's, which keeps it float32
    assert base["paligemma_with_expert.gemma_expert.model.layers.0.input_layernorm.dense.weight"] == "F32"


VISION_KEY = "paligemma_with_expert.paligemma.model.vision_tower.vision_model.embeddings.patch_embedding.weight"


def test_source_is_told_from_files(tmp_path):
    assert detect_source(_upstream(tmp_path, "openpi-converted", name="a").directory).kind == "openpi"
    lerobot = detect_source(_upstream(tmp_path, "lerobot-train", name="b").directory)
    assert (lerobot.kind, lerobot.horizon, lerobot.execute_steps, lerobot.max_tokens) == ("lerobot", 50, 10, 128)
    base = detect_source(_upstream(tmp_path, "lerobot-base", name="c").directory)
    assert base.kind == "lerobot" and base.layout == "lerobot"  # bare names, LeRobot's files
    plain = write_synthetic_checkpoint(str(tmp_path / "d"), seed=SEED, tokenizer=False)
    assert detect_source(plain.directory).kind == "unknown"
    (tmp_path / "d" / "metadata.pt").write_bytes(b"")  # openpi's PyTorch training save
    assert detect_source(plain.directory).kind == "openpi"
    os.remove(tmp_path / "b" / "config.json")  # the processors alone still say LeRobot
    assert detect_source(str(tmp_path / "b")).evidence == "policy_preprocessor.json"
    (tmp_path / "d" / "config.json").write_text(json.dumps({"hidden_size": 3}))
    assert "is not read" in detect_source(plain.directory).warnings[0]


def test_sources_that_cannot_be_served_are_refused(tmp_path):
    ckpt = _upstream(tmp_path, "lerobot-train")
    config_path = os.path.join(ckpt.directory, "config.json")
    with open(config_path) as f:
        config = json.load(f)
    for key in ("use_relative_actions", "use_proprioceptive_memory", "use_visual_memory"):
        with open(config_path, "w") as f:
            json.dump(dict(config, **{key: True}), f)
        with pytest.raises(CheckpointImportError, match=rf"'{key}' is true"):
            detect_source(ckpt.directory)
    with open(config_path, "w") as f:
        json.dump(dict(config, type="pi0"), f)
    with pytest.raises(CheckpointImportError, match=r"'type' is 'pi0'; only LeRobot's π0.5 policy \('pi05'\)"):
        detect_source(ckpt.directory)
    with open(config_path, "w") as f:
        json.dump(dict(config, chunk_size=8, n_action_steps=9), f)
    with pytest.raises(CheckpointImportError, match="'n_action_steps' 9 exceeds 'chunk_size' 8"):
        detect_source(ckpt.directory)
    os.remove(config_path)
    pre_path = os.path.join(ckpt.directory, "policy_preprocessor.json")
    with open(pre_path) as f:
        pre = json.load(f)
    pre["steps"][2]["config"]["enabled"] = True
    with open(pre_path, "w") as f:
        json.dump(pre, f)
    with pytest.raises(CheckpointImportError, match=r"step 2 \(relative_actions_processor\) is enabled"):
        detect_source(ckpt.directory)
    with open(config_path, "w") as f:
        json.dump({"action_horizon": 10}, f)  # openpi's converter config beside LeRobot's processors
    with pytest.raises(CheckpointImportError, match="remove the file that does not belong"):
        detect_source(ckpt.directory)


def test_openpi_converted_imports_with_the_libero_state_input(shared_tokenizer, tiny_inputs, tmp_path):
    ckpt = _upstream(tmp_path, "openpi-converted")
    assert os.path.isfile(os.path.join(ckpt.directory, "assets", LIBERO_ASSET, "norm_stats.json"))
    manifest, report = _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", strict=True)
    assert report.source == "openpi" and report.layout == "openpi" and report.lm_head == "used-as-embed_tokens"
    assert report.ignored == [EXPERT_LM_HEAD_KEY] and report.dtypes == {"BF16": len(load_file(ckpt.weights))}
    assert manifest["state_input"] == "none"  # pi05_libero: discrete_state_input=False
    assert (manifest["horizon"], manifest["default_execute_steps"]) == (10, 5)
    source = manifest["source"]
    assert source["asset_id"] == LIBERO_ASSET  # the only norm_stats.json below assets/
    assert source["state_input"] == {"value": "none",
                                     "from": "profile libero: openpi config pi05_libero (state input none)"}
    assert source["horizon"] == {"value": 10, "from": "config.json action_horizon"}
    assert source["stats"]["state"]["keys"] == ["norm_stats.state.q01", "norm_stats.state.q99"]
    assert source["stats"]["actions"]["file"] == os.path.abspath(ckpt.norm_stats)
    stats = _norm_json(ckpt)
    assert manifest["normalization"] == {
        "mode": "quantile",
        "state": {"q01": stats["state"]["q01"], "q99": stats["state"]["q99"]},
        "actions": {"q01": stats["actions"]["q01"], "q99": stats["actions"]["q99"]},
    }
    reference = _policy_from_file(ckpt.weights, manifest)
    assert _max_diff_to_writer(str(tmp_path / "b"), reference, _inputs_for(tiny_inputs, 10)) <= TOLERANCE


def test_the_state_input_is_never_guessed(shared_tokenizer, native_profile, tmp_path):
    ckpt = _upstream(tmp_path, "openpi-converted")
    with pytest.raises(CheckpointImportError, match=r"profile 'tiny-native' has no 'openpi_config'.*--state-input"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", profile=native_profile)
    manifest, _ = _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", state_input="prompt")
    assert manifest["state_input"] == "discrete_in_prompt"  # the flag wins over the profile
    # pi05_droid keeps the state in the prompt (its stats would be DROID's 8 action dims)
    assert resolve_state_input(None, detect_source(ckpt.directory), load_profile("droid")) == (
        "discrete_in_prompt", "profile droid: openpi config pi05_droid (state input prompt)")
    plain = write_synthetic_checkpoint(str(tmp_path / "plain"), seed=SEED, tokenizer=False)
    with pytest.raises(CheckpointImportError, match=r"neither openpi's nor LeRobot's .*--state-input none"):
        import_checkpoint(plain.directory, None, shared_tokenizer, "libero", str(tmp_path / "d"), log=_quiet)
    lerobot = _upstream(tmp_path, "lerobot-train", name="lerobot")
    manifest, _ = _import_upstream(lerobot, shared_tokenizer, tmp_path / "e")
    assert manifest["state_input"] == "discrete_in_prompt"  # LeRobot, whatever the libero profile says
    with pytest.raises(CheckpointImportError, match="--state-input must be one of"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "f", state_input="tokens")


def test_horizon_and_k_come_from_config_json(shared_tokenizer, tmp_path):
    ckpt = _upstream(tmp_path, "openpi-converted", horizon=15)
    warnings = []
    manifest, report = _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", log=warnings.append)
    assert (manifest["horizon"], manifest["default_execute_steps"]) == (15, 5)
    named = [w for w in report.warnings if "horizon 10" in w and "action_horizon 15" in w]
    assert len(named) == 1 and any(named[0] in line for line in warnings)  # the warning is printed too
    manifest, report = _import_upstream(ckpt, shared_tokenizer, tmp_path / "c", horizon=4)
    assert (manifest["horizon"], manifest["default_execute_steps"]) == (4, 4)  # the profile's K = 5, cut
    assert manifest["source"]["execute_steps"]["from"] == "profile libero, cut to the horizon"
    assert any("K = 5 (profile libero) exceeds the horizon 4" in w for w in report.warnings)
    assert not any("action_horizon" in w for w in report.warnings)  # the flag chose: nothing to warn about
    manifest, _ = _import_upstream(ckpt, shared_tokenizer, tmp_path / "d", execute_steps=15)
    assert manifest["default_execute_steps"] == 15
    with pytest.raises(CheckpointImportError, match=r"--execute-steps 16 exceeds the horizon 15 \(config.json"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "e", execute_steps=16)
    with pytest.raises(CheckpointImportError, match="--horizon must be a positive int"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "e", horizon=0)


def test_missing_assets_name_the_converter_gap(shared_tokenizer, tmp_path):
    ckpt = _upstream(tmp_path, "openpi-converted", assets=False)
    with pytest.raises(CheckpointImportError) as e:
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b")
    message = str(e.value)
    assert os.path.join(ckpt.directory, "assets", "<asset id>", "norm_stats.json") in message
    assert "#638" in message and "copy the training checkpoint's assets/" in message and "--norm-stats" in message
    elsewhere = tmp_path / "stats" / "norm_stats.json"
    elsewhere.parent.mkdir()
    elsewhere.write_text(json.dumps(synthetic_norm_stats(SEED, 8, 7)))
    manifest, _ = _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", norm_stats=str(elsewhere))
    assert manifest["source"]["stats"]["state"]["file"] == str(elsewhere) and manifest["source"]["asset_id"] is None
    with pytest.raises(CheckpointImportError, match="--norm-stats .*nope.json: no such file"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", norm_stats=str(tmp_path / "nope.json"))


def test_asset_id_is_found_or_asked_for(shared_tokenizer, tmp_path):
    ckpt = _upstream(tmp_path, "openpi-converted")
    second = os.path.join(ckpt.directory, "assets", "droid")
    os.makedirs(second)
    with open(os.path.join(second, "norm_stats.json"), "w") as f:
        json.dump(synthetic_norm_stats(SEED + 9, 8, 8), f)
    with pytest.raises(CheckpointImportError,
                       match=r"holds 2 norm_stats.json \(asset ids \['droid', 'physical-intelligence/libero'\]\); "
                             r"pass --asset-id"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b")
    manifest, _ = _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", asset_id="droid")
    assert manifest["source"]["asset_id"] == "droid"
    assert manifest["normalization"]["actions"]["q01"] == synthetic_norm_stats(SEED + 9, 8, 8)["norm_stats"][
        "actions"]["q01"][:7]


def _lerobot_quantiles_torch(x, q01, q99, eps, inverse=False):
    """LeRobot's QUANTILES as normalize_processor.py writes it, torch float32."""
    x, q01, q99 = (torch.as_tensor(np.asarray(v, np.float32)) for v in (x, q01, q99))
    denom = q99 - q01
    denom = torch.where(denom == 0, torch.tensor(eps, dtype=torch.float32), denom)
    return ((x + 1.0) * denom / 2.0 + q01 if inverse else 2.0 * (x - q01) / denom - 1.0).numpy()


def test_lerobot_train_imports_its_processor_stats(shared_tokenizer, tiny_inputs, tmp_path):
    ckpt = _upstream(tmp_path, "lerobot-train")
    assert not os.path.exists(os.path.join(ckpt.directory, "assets"))
    manifest, report = _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", strict=True)
    assert report.source == "lerobot" and report.layout == "lerobot" and report.renamed == len(load_file(ckpt.weights))
    assert manifest["state_input"] == "discrete_in_prompt"
    assert (manifest["horizon"], manifest["default_execute_steps"]) == (50, 10)  # chunk_size, n_action_steps
    assert any("horizon 10" in w and "chunk_size 50" in w for w in report.warnings)
    assert any("default_execute_steps 5" in w and "n_action_steps 10" in w for w in report.warnings)
    pre = load_file(os.path.join(ckpt.directory, "policy_preprocessor_step_3_normalizer_processor.safetensors"))
    post = load_file(os.path.join(ckpt.directory, "policy_postprocessor_step_0_unnormalizer_processor.safetensors"))
    norm = manifest["normalization"]
    assert norm["mode"] == "lerobot_quantiles"
    assert norm["state"] == {"q01": pre["observation.state.q01"].tolist(), "q99": pre["observation.state.q99"].tolist(),
                             "eps": 1e-8}
    assert norm["actions"] == {"q01": post["action.q01"].tolist(), "q99": post["action.q99"].tolist(), "eps": 1e-8}
    assert norm["state"]["q01"][6] == norm["state"]["q99"][6]  # the constant dim: LeRobot's eps case
    stats = manifest["source"]["stats"]
    assert stats["state"]["file"].endswith("policy_preprocessor_step_3_normalizer_processor.safetensors")
    for bad in (0.0, -1e-8, float("inf"), "1e-8"):
        broken = json.loads(json.dumps(manifest))
        broken["normalization"]["actions"]["eps"] = bad
        with pytest.raises(ValueError, match="normalization.actions.eps must be a finite number > 0"):
            validate_manifest(broken)
    assert stats["actions"]["keys"] == ["action.q01", "action.q99"]
    validate_manifest(manifest, str(tmp_path / "b"))
    # The bundle's normalizer (the runtime's formula, mirrored bit for bit) is LeRobot's.
    rng = np.random.default_rng(0)
    for key, lo, hi in (("state", pre["observation.state.q01"], pre["observation.state.q99"]),
                        ("actions", post["action.q01"], post["action.q99"])):
        ours = QuantileNormalizer.from_manifest(norm, key)
        x = (lo.numpy() + rng.uniform(-0.3, 1.3, (64, lo.numel())) * (hi - lo).numpy()).astype(np.float32)
        x[:3, :] = lo.numpy()
        y = rng.uniform(-1.2, 1.2, (64, lo.numel())).astype(np.float32)
        assert np.array_equal(ours.normalize(x).view(np.uint32),
                              _lerobot_quantiles_torch(x, lo, hi, 1e-8).view(np.uint32))
        assert np.array_equal(ours.unnormalize(y).view(np.uint32),
                              _lerobot_quantiles_torch(y, lo, hi, 1e-8, inverse=True).view(np.uint32))
    reference = _policy_from_file(ckpt.weights, manifest)
    assert _max_diff_to_writer(str(tmp_path / "b"), reference, _inputs_for(tiny_inputs, 50)) <= TOLERANCE
    assert _max_diff_to_writer(str(tmp_path / "b"), ckpt.policy, _inputs_for(tiny_inputs, 50)) <= TOLERANCE  # f32


def _edit_json(path, edit):
    with open(path) as f:
        doc = json.load(f)
    edit(doc)
    with open(path, "w") as f:
        json.dump(doc, f)


def test_lerobot_stats_problems_are_named(shared_tokenizer, native_profile, tmp_path):
    ckpt = _upstream(tmp_path, "lerobot-train")
    narrow = dict(SAME_AS_TINY, name="narrow", state_dim=7)
    path = tmp_path / "narrow.json"
    path.write_text(json.dumps(narrow))
    with pytest.raises(CheckpointImportError,
                       match=r"observation.state.q01 has 8 dims but the profile's state_dim is 7; LeRobot writes"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", profile=str(path))
    manifest, _ = _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", profile=str(path), state_input="none")
    assert len(manifest["normalization"]["state"]["q01"]) == 7  # no state in the prompt: cut as openpi's
    with pytest.raises(CheckpointImportError, match="--norm mean_std applies to an openpi norm_stats.json"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", norm="mean_std")
    post_json = os.path.join(ckpt.directory, "policy_postprocessor.json")
    _edit_json(post_json, lambda d: d["steps"][0]["config"]["norm_map"].update(ACTION="MEAN_STD"))
    with pytest.raises(CheckpointImportError, match=r"norm_map.ACTION is 'MEAN_STD'; only QUANTILES"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b")
    _edit_json(post_json, lambda d: d["steps"][0]["config"]["norm_map"].update(ACTION="QUANTILES"))
    state_file = os.path.join(ckpt.directory, "policy_preprocessor_step_3_normalizer_processor.safetensors")
    tensors = load_file(state_file)
    del tensors["observation.state.q99"]
    save_file(tensors, state_file)
    with pytest.raises(CheckpointImportError, match=r"no tensor observation.state.q99 \(QUANTILES needs q01 and q99"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b")
    os.remove(state_file)
    with pytest.raises(CheckpointImportError, match=r"step 3 \(normalizer_processor\) names .* does not exist"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b")


def test_lerobot_base_needs_norm_stats(shared_tokenizer, tiny_inputs, tmp_path):
    ckpt = _upstream(tmp_path, "lerobot-base")
    with pytest.raises(CheckpointImportError) as e:
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b")
    message = str(e.value)
    assert "step 3 (normalizer_processor): no state_file (no stats)" in message
    assert "lerobot/pi05_base ships a normalizer without any: pass --norm-stats FILE" in message
    stats = tmp_path / "norm_stats.json"
    stats.write_text(json.dumps(synthetic_norm_stats(SEED, 8, 7)))
    manifest, report = _import_upstream(ckpt, shared_tokenizer, tmp_path / "b", norm_stats=str(stats), strict=True)
    assert report.source == "lerobot" and report.renamed == 0 and set(report.dtypes) == {"BF16", "F32"}
    assert manifest["normalization"]["mode"] == "quantile"  # an openpi file: openpi's formula
    assert (manifest["horizon"], manifest["default_execute_steps"], manifest["state_input"]) == (
        50, 50, "discrete_in_prompt")
    reference = _policy_from_file(ckpt.weights, manifest)
    assert _max_diff_to_writer(str(tmp_path / "b"), reference, _inputs_for(tiny_inputs, 50)) <= TOLERANCE


def test_config_json_must_fit_the_weights(shared_tokenizer, tmp_path):
    ckpt = _upstream(tmp_path, "openpi-converted")
    config = os.path.join(ckpt.directory, "config.json")
    _edit_json(config, lambda d: d.update(action_dim=24))
    with pytest.raises(CheckpointImportError,
                       match=r"'action_dim' is 24 but the weights' config 'tiny' has action_dim 32"):
        _import_upstream(ckpt, shared_tokenizer, tmp_path / "b")
    source = SourceInfo("openpi", "test", ckpt.directory, variants=("gemma_2b_lora", "gemma_300m"))
    warned = []
    check_source_config(source, CONFIGS["pi05"], load_profile("libero"), warned.append)
    assert len(warned) == 1 and "gemma_2b_lora" in warned[0] and "#958" in warned[0]
    source.variants = ("gemma_300m", "gemma_300m")
    with pytest.raises(CheckpointImportError,
                       match=r"variants \['gemma_300m', 'gemma_300m'\] do not fit config 'pi05'"):
        check_source_config(source, CONFIGS["pi05"], load_profile("libero"), warned.append)
    check_source_config(source, CONFIGS["tiny"], load_profile("libero"), warned.append)  # no variants known: fine
    source.max_state_dim = 4
    with pytest.raises(CheckpointImportError, match="state_dim 8 exceeds .*'max_state_dim' 4"):
        check_source_config(source, CONFIGS["tiny"], load_profile("libero"), warned.append)


def test_lerobot_max_tokens_and_steps_come_from_config_json(shared_tokenizer, tmp_path):
    ckpt = _upstream(tmp_path, "lerobot-train")
    _edit_json(os.path.join(ckpt.directory, "config.json"),
               lambda d: d.update(tokenizer_max_length=96, num_inference_steps=7))
    manifest, report = _import_upstream(ckpt, shared_tokenizer, tmp_path / "b")
    assert (manifest["max_tokens"], manifest["default_num_steps"]) == (96, 7)
    assert manifest["prefix_len"] == 3 * CONFIGS["tiny"].tokens_per_image + 96
    assert any("max_tokens 96 from config.json tokenizer_max_length" in n for n in report.notes)
