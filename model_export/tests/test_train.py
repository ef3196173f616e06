"""train.py: the flow-matching objective, the schedule, a 3-step run, and the trained-export path."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

import synthetic_demos
from seam_export.closed_loop import BundlePolicy
from seam_export.config import CONFIGS, count_params
from seam_export.demos import ChunkSampler, load_demos, norm_stats
from seam_export.export import write_bundle
from seam_export.manifest import load_manifest, validate_manifest
from seam_export.sim_lib import SimLibrary, TopViewCamera, default_lib_path
from seam_export.train import (
    CONFIG_NAME,
    LOG_NAME,
    FlowMatchingTrainer,
    PromptReadout,
    TrainArgs,
    learning_rate,
    prompt_state_targets,
    sample_time,
    split_episodes,
    train,
)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CFG = CONFIGS["bifurcation"]


def _quiet(_msg):
    pass


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    return synthetic_demos.write(str(tmp_path_factory.mktemp("demos") / "demos.json"), episodes_per_task=4)


def _args(demo_file, out, **kw):
    # The masked camera unless a test asks for the top view (which needs libseam_sim_c.so).
    base = dict(demos=demo_file, out=str(out), steps=3, batch=4, draws=2, warmup=1, log_every=1, eval_every=2,
                eval_batch=4, holdout=0.25, prefix_steps=2, prefix_batch=4, prefix_warmup=1, camera="none")
    base.update(kw)
    return TrainArgs(**base)


@pytest.fixture(scope="module")
def trained(demo_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("trained")
    summary = train(_args(demo_file, out), log=_quiet, argv=["--demos", demo_file])
    return str(out), summary


def _expert_state(bundle):
    module = torch.jit.load(os.path.join(bundle, "expert.pt"))
    return {k: v.clone() for k, v in module.state_dict().items()}


def test_time_schedule_is_beta_1_5_1():
    t = sample_time(200_000, torch.Generator().manual_seed(0)).double()
    assert t.min() >= 0.001 and t.max() <= 1.0
    assert abs(t.mean().item() - (0.001 + 0.999 * 0.6)) < 0.005  # Beta(1.5, 1) mean 0.6
    # CDF of Beta(1.5, 1) is x^1.5: a third of the draws lie below ~0.48, favouring the noisy end.
    assert abs((t < 0.5).double().mean().item() - ((0.5 - 0.001) / 0.999) ** 1.5) < 0.005


def test_learning_rate_warms_up_then_decays_to_the_floor():
    def lr(step):
        return learning_rate(step, steps=100, warmup=10, peak=1e-3, min_ratio=0.1)

    assert lr(0) == pytest.approx(1e-4)
    assert lr(9) == pytest.approx(1e-3)
    assert lr(10) == pytest.approx(1e-3)
    assert lr(55) == pytest.approx(1e-4 + 0.9e-3 * 0.5, rel=1e-6)
    assert lr(100) == pytest.approx(1e-4)
    lrs = [lr(s) for s in range(10, 101)]
    assert all(a >= b for a, b in zip(lrs, lrs[1:]))


def test_loss_is_flow_matching_on_real_dims(demo_file):
    demos = load_demos(demo_file)
    stats = norm_stats(demos)
    sampler = ChunkSampler(demos, stats, CFG.horizon, CFG.action_dim)
    trainer = FlowMatchingTrainer(CFG, seed=3)
    prompts, states, chunks = sampler.sample(3, torch.Generator().manual_seed(1))
    with torch.no_grad():
        loss = trainer.loss(prompts, states, chunks, draws=2, generator=torch.Generator().manual_seed(9))
        # The same draws by hand: eps first, then t, from one generator.
        gen = torch.Generator().manual_seed(9)
        x0 = torch.from_numpy(chunks).repeat_interleave(2, dim=0)
        eps = torch.randn(x0.shape, generator=gen)
        t = sample_time(6, gen)
        x_t = (1 - t[:, None, None]) * x0 + t[:, None, None] * eps
        K, V, mask = trainer.prefix(*trainer.observation(prompts, states))
        v = trainer.expert(x_t, t, K.repeat_interleave(2, 1), V.repeat_interleave(2, 1), mask.repeat_interleave(2, 0))
        manual = ((v - (eps - x0))[:, :, :3] ** 2).mean()
        all_dims = ((v - (eps - x0)) ** 2).mean()
    assert torch.allclose(loss, manual, rtol=1e-6, atol=0)
    assert not torch.allclose(loss, all_dims)  # padding dims are not in the loss


def test_prefix_stage_targets_are_the_prompt_bin_centres():
    states = np.array([[0.0, -1.0, 0.999, -3.0]], dtype=np.float32)
    # bins 128, 0, 255, 0 (clipped): what the prompt spells, as the centre of each bin
    expected = [-1 + 128.5 / 128, -1 + 0.5 / 128, -1 + 255.5 / 128, -1 + 0.5 / 128]
    assert prompt_state_targets(states)[0].tolist() == pytest.approx(expected)


def test_prompt_readout_reads_only_valid_prefix_tokens():
    readout = PromptReadout(CFG, seed=0)
    g = torch.Generator().manual_seed(0)
    K = torch.randn(CFG.num_layers, 2, CFG.prefix_len, CFG.head_dim, generator=g)
    V = torch.randn(K.shape, generator=g)
    cut = CFG.prefix_len // 2
    mask = torch.ones(2, CFG.prefix_len, dtype=torch.bool)
    mask[:, cut:] = False
    out = readout(K, V, mask)
    assert out.shape == (2, CFG.state_dim)
    K2, V2 = K.clone(), V.clone()
    K2[:, :, cut:] += 5.0
    V2[:, :, cut:] -= 3.0
    assert torch.equal(readout(K2, V2, mask), out)
    assert not torch.equal(readout(K2, V2, torch.ones_like(mask)), out)


def test_observation_masks_the_camera(demo_file):
    trainer = FlowMatchingTrainer(CFG, seed=0)
    images, image_mask, tokens, token_mask = trainer.observation(["go"], np.zeros((1, 4), np.float32))
    s = CFG.vision.image_size
    assert images.shape == (1, 1, 3, s, s) and bool((images == -1).all())
    assert not image_mask.any()
    # BOS, the text bytes and one token per state value.
    assert tokens.shape == (1, CFG.max_tokens) and int(token_mask.sum()) == 1 + len("Task: go, State: ;\nAction: ") + 4


def _sim_lib():
    path = default_lib_path()
    assert path and os.path.isfile(path), "build libseam_sim_c.so first (scripts/build.sh), or set SEAM_SIM_C_LIB"
    return path


def test_top_view_images_reach_the_prefix_as_the_server_scales_them():
    camera = TopViewCamera(SimLibrary(_sim_lib()), CFG.vision.image_size)
    raw = np.array([[0.0, -0.9, 0.0, 0.0], [0.3, 0.2, 1.0, 1.0]], np.float32)
    rgb = camera.render([0, 4], raw)
    s = CFG.vision.image_size
    assert rgb.shape == (2, s, s, 3) and rgb.dtype == np.uint8 and rgb[..., 0].max() > 150
    trainer = FlowMatchingTrainer(CFG, seed=0)
    states = np.zeros((2, 4), np.float32)
    pixels, image_mask, _, _ = trainer.observation(["go", "go"], states, rgb)
    assert bool(image_mask.all())
    # Channel-first, x / 255 * 2 - 1 in float32: what ResizeWithPad copies for an image at size.
    expected = torch.from_numpy(rgb[1, :, :, 2].astype(np.float32)) / 255.0 * 2.0 - 1.0
    assert torch.equal(pixels[1, 0, 2], expected)
    with torch.no_grad():
        K_img, _, mask_img = trainer.prefix_cache(["go", "go"], states, rgb)
        K_none, _, mask_none = trainer.prefix_cache(["go", "go"], states)
    assert bool(mask_img[:, : CFG.tokens_per_image].all()) and not mask_none[:, : CFG.tokens_per_image].any()
    # The picture changes what the action tokens attend to, and differs between the two views.
    assert not torch.allclose(K_img, K_none)
    assert not torch.allclose(K_img[:, 0], K_img[:, 1])


def test_training_with_the_top_view_records_it_for_the_evaluators(demo_file, tmp_path):
    summary = train(_args(demo_file, tmp_path, camera="top-view", sim_lib=_sim_lib(), steps=2, prefix_steps=0),
                    log=_quiet)
    assert summary["args"]["camera"] == "top-view"
    with open(os.path.join(tmp_path, CONFIG_NAME)) as f:
        assert json.load(f)["args"]["camera"] == "top-view"
    assert BundlePolicy(str(tmp_path)).top_view
    with pytest.raises(ValueError, match="camera must be one of"):
        train(_args(demo_file, tmp_path / "bad", camera="wrist"), log=_quiet)


def test_holdout_split_takes_the_last_episodes_per_task(demo_file):
    demos = load_demos(demo_file)
    train_eps, held = split_episodes(demos, 0.25)
    assert len(held) == 3 and len(train_eps) == 9
    assert {e.task for e in held} == {0, 1, 2}
    assert all(e.seed == max(x.seed for x in demos.episodes if x.task == e.task) for e in held)


def test_three_step_run_writes_bundle_log_and_config(trained, demo_file):
    out, summary = trained
    manifest = load_manifest(out)
    validate_manifest(manifest, out)
    assert manifest["config"] == "bifurcation" and manifest["name"] == "pi05-bifurcation"
    counts = count_params(CFG)
    assert manifest["param_count"] == {"prefix": counts["prefix"], "expert": counts["expert"]}
    # The manifest carries the demos' statistics, not the random-init identity stats.
    assert manifest["normalization"] == norm_stats(load_demos(demo_file)).manifest_entry()
    assert manifest["normalization"]["actions"]["q01"] != [-1.0] * 3
    with open(os.path.join(out, LOG_NAME)) as f:
        records = [json.loads(line) for line in f]
    assert [(r["stage"], r["step"]) for r in records] == [("prefix", 1), ("prefix", 2), ("flow", 1), ("flow", 2),
                                                          ("flow", 3)]
    assert all(np.isfinite(r["loss"]) and r["eta_s"] >= 0 and r["cpu_sec_per_step"] > 0 for r in records)
    assert records[-1]["eta_s"] == 0
    assert "held_out_loss" in records[3] and "held_out_loss" not in records[2]
    with open(os.path.join(out, CONFIG_NAME)) as f:
        config = json.load(f)
    assert config["args"]["steps"] == 3 and config["args"]["prefix_steps"] == 2 and config["args"]["seed"] == 0
    assert set(config["stage_seconds"]) == {"prefix", "flow"}
    assert config["command"].startswith("/usr/bin/python3 -m seam_export.train --demos")
    assert config["model_config"]["max_tokens"] == CFG.max_tokens
    assert config["bundle_files"] == manifest["files"]
    assert config["demos"]["train_episodes"] == 9 and config["demos"]["held_out_episodes"] == 3
    assert config == json.loads(json.dumps(summary))


def test_cotraining_logs_the_readout(demo_file, tmp_path):
    summary = train(_args(demo_file, tmp_path, prefix_steps=0, readout_weight=0.5, steps=2, eval_every=2), log=_quiet)
    with open(os.path.join(str(tmp_path), LOG_NAME)) as f:
        records = [json.loads(line) for line in f]
    assert [r["stage"] for r in records] == ["flow", "flow"]
    assert all(r["readout_loss"] > 0 for r in records)
    assert len(records[-1]["held_out_rmse_bins"]) == CFG.state_dim
    assert "0.5" in summary["objective"]["prefix_readout_cotraining"]
    assert summary["objective"]["prefix_pretraining"] is None
    validate_manifest(load_manifest(str(tmp_path)), str(tmp_path))


def test_weight_average_ramps_and_swaps():
    from seam_export.train import WeightAverage

    p = torch.nn.Parameter(torch.zeros(3))
    avg = WeightAverage([p], decay=0.99)
    with torch.no_grad():
        p.fill_(10.0)
    avg.update()  # first decay is 1/10: the average moves 90% of the way
    assert torch.allclose(avg.shadow[0], torch.full((3,), 9.0))
    avg.swap()
    assert torch.allclose(p.detach(), torch.full((3,), 9.0)) and torch.allclose(avg.shadow[0], torch.full((3,), 10.0))
    avg.swap()
    assert torch.allclose(p.detach(), torch.full((3,), 10.0))


def test_ema_weights_are_exported(trained, demo_file, tmp_path):
    out, _ = trained
    summary = train(_args(demo_file, tmp_path, ema_decay=0.9), log=_quiet)
    assert summary["exported_weights"] == "ema" and summary["final_held_out_loss_ema"] is not None
    last, averaged = _expert_state(out), _expert_state(str(tmp_path))
    assert not all(torch.equal(last[k], averaged[k]) for k in last)


def test_training_changes_the_weights_deterministically(trained, demo_file, tmp_path):
    out, _ = trained
    again = tmp_path / "again"
    train(_args(demo_file, again), log=_quiet)
    first, second = _expert_state(out), _expert_state(str(again))
    assert all(torch.equal(first[k], second[k]) for k in first)
    other = tmp_path / "other_seed"
    train(_args(demo_file, other, seed=1), log=_quiet)
    assert not all(torch.equal(first[k], v) for k, v in _expert_state(str(other)).items())
    # Training moved the weights off their (seed 0) init.
    init = FlowMatchingTrainer(CFG, seed=0).expert.state_dict()
    moved = [k for k, v in init.items() if not torch.equal(v, first[k])]
    assert len(moved) > len(init) // 2


def test_trained_export_path_matches_the_eager_policy(demo_file, tmp_path):
    demos = load_demos(demo_file)
    stats = norm_stats(demos)
    sampler = ChunkSampler(demos, stats, CFG.horizon, CFG.action_dim)
    trainer = FlowMatchingTrainer(CFG, seed=5)
    opt = torch.optim.AdamW(trainer.policy.parameters(), lr=1e-2)
    loss = trainer.loss(*sampler.sample(2, torch.Generator().manual_seed(0)), draws=2,
                        generator=torch.Generator().manual_seed(1))
    loss.backward()
    opt.step()
    prompts = [t.prompt for t in demos.tasks]
    manifest = write_bundle(trainer.policy, 5, str(tmp_path), normalization=stats.manifest_entry(), log=_quiet,
                            example_prompts=prompts)
    validate_manifest(manifest, str(tmp_path))
    assert manifest["normalization"]["state"]["q01"] == stats.state_q01
    assert manifest["example_prompts"] == prompts
    too_long = dict(manifest, example_prompts=["x" * manifest["max_tokens"]])
    with pytest.raises(ValueError, match="max_tokens"):
        validate_manifest(too_long)
    assert not any(p.requires_grad for p in trainer.policy.parameters())
    prompts, states, chunks = sampler.sample(3, torch.Generator().manual_seed(4))
    obs = trainer.observation(prompts, states)
    prefix = torch.jit.load(str(tmp_path / "prefix.pt"))
    expert = torch.jit.load(str(tmp_path / "expert.pt"))
    with torch.no_grad():
        K, V, mask = trainer.prefix(*obs)
        Ks, Vs, masks = prefix(*obs)
        x, t = torch.from_numpy(chunks), torch.tensor([0.9, 0.5, 0.1])
        v, vs = trainer.expert(x, t, K, V, mask), expert(x, t, Ks, Vs, masks)
    assert torch.equal(mask, masks)
    assert (K - Ks).abs().max() <= 1e-5 and (v - vs).abs().max() <= 1e-5


def test_cli_rejects_bad_demos_and_bad_arguments(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "other"}))
    proc = subprocess.run([sys.executable, "-m", "seam_export.train", "--demos", str(bad), "--out",
                           str(tmp_path / "o"), "--steps", "1"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 1 and "format" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "seam_export.train", "--demos", str(bad)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2


def test_state_token_rows_start_ordered_and_the_rest_as_drawn():
    import dataclasses
    from seam_export.pi05 import Pi05Policy, init_weights
    from seam_export.prompt import FIRST_STATE_TOKEN_ID, STATE_TOKEN_VOCAB_SIZE
    from seam_export.train import init_state_token_embeddings

    tiny = CONFIGS["tiny"]
    cfg = dataclasses.replace(tiny, state_input="state_tokens",
                              lm=dataclasses.replace(tiny.lm, vocab_size=STATE_TOKEN_VOCAB_SIZE))
    cfg.validate()
    drawn = init_weights(Pi05Policy(cfg), 3)
    table = drawn.paligemma_with_expert.paligemma.model.language_model.embed_tokens.weight
    before = table.detach().clone()
    init_state_token_embeddings(drawn, 3)
    after = table.detach()
    assert torch.equal(after[:FIRST_STATE_TOKEN_ID], before[:FIRST_STATE_TOKEN_ID])
    rows = torch.nn.functional.normalize(after[FIRST_STATE_TOKEN_ID:], dim=1)
    assert rows.shape[0] == 256
    neighbours = (rows[1:] * rows[:-1]).sum(1)
    far = (rows[128:] * rows[:128]).sum(1)
    # Adjacent bins start close but distinct; bins half the range apart start unrelated.
    assert neighbours.min() > 0.8 and neighbours.max() < 0.999
    assert far.abs().mean() < 0.3
    # The scale matches the drawn rows', so no token starts louder than the text.
    ratio = after[FIRST_STATE_TOKEN_ID:].std() / before[:FIRST_STATE_TOKEN_ID].std()
    assert 0.8 < ratio < 1.25
    # A config whose vocabulary cannot hold the bins is refused.
    with pytest.raises(ValueError, match="state_tokens"):
        dataclasses.replace(tiny, state_input="state_tokens").validate()


def _prefix_state(bundle):
    module = torch.jit.load(os.path.join(bundle, "prefix.pt"))
    return {k: v.clone() for k, v in module.state_dict().items()}


def test_a_resumed_run_reproduces_the_uninterrupted_one_bit_for_bit(demo_file, tmp_path):
    common = dict(prefix_steps=0, steps=6, ema_decay=0.9, autocast="bf16", state_bounds="workspace")
    whole = tmp_path / "whole"
    train(_args(demo_file, whole, **common), log=_quiet)
    # The same run, stopped after its step-3 checkpoint (stop_after; steps=3 would change the
    # LR schedule), then resumed.
    ck = tmp_path / "ck"
    first = tmp_path / "first"
    stopped = train(_args(demo_file, first, checkpoint_dir=str(ck), checkpoint_every=3, stop_after=3, **common),
                    log=_quiet)
    assert stopped == {"stopped_at": 3}
    assert os.path.isfile(ck / "checkpoint.pt")
    state = torch.load(ck / "checkpoint.pt")
    assert state["step"] == 3 and len(state["log"]["records"]) == 3
    resumed = tmp_path / "resumed"
    train(_args(demo_file, resumed, checkpoint_dir=str(ck), resume=True, **common), log=_quiet)
    for load in (_expert_state, _prefix_state):
        a, b = load(str(whole)), load(str(resumed))
        assert all(torch.equal(a[k], b[k]) for k in a)
    with open(whole / LOG_NAME) as f:
        whole_log = [json.loads(line) for line in f]
    with open(resumed / LOG_NAME) as f:
        resumed_log = [json.loads(line) for line in f]
    assert [r["step"] for r in resumed_log] == list(range(1, 7))
    assert [r["loss"] for r in resumed_log] == [r["loss"] for r in whole_log]
    # A checkpoint of other arguments is refused, naming the file.
    with pytest.raises(ValueError, match="checkpoint.pt was written by a run with other arguments"):
        train(_args(demo_file, tmp_path / "x", checkpoint_dir=str(ck), resume=True, **dict(common, lr=5e-4)),
              log=_quiet)


def test_a_finished_run_is_extended_with_the_longer_runs_schedule(demo_file, tmp_path):
    common = dict(prefix_steps=0, ema_decay=0.9, autocast="bf16", state_bounds="workspace", warmup=1)
    ck = tmp_path / "ck"
    train(_args(demo_file, tmp_path / "short", checkpoint_dir=str(ck), checkpoint_every=100, steps=4, **common),
          log=_quiet)
    assert torch.load(ck / "checkpoint.pt")["step"] == 4, "the last step is checkpointed"
    out = tmp_path / "long"
    train(_args(demo_file, out, checkpoint_dir=str(ck), checkpoint_every=100, steps=6, resume=True, extend_from=4,
                **common), log=_quiet)
    with open(out / LOG_NAME) as f:
        log = [json.loads(line) for line in f]
    assert [r["step"] for r in log] == list(range(1, 7))
    # Steps 5 and 6 follow the 6-step cosine, steps 1-4 the 4-step one they were run with.
    args = _args(demo_file, out, **common)
    for r in log[4:]:
        assert r["lr"] == pytest.approx(learning_rate(r["step"] - 1, 6, args.warmup, args.lr, args.min_lr_ratio))
    assert log[3]["lr"] == pytest.approx(learning_rate(3, 4, args.warmup, args.lr, args.min_lr_ratio))
    # Extending from a step count the checkpoint was not written at, or without resume, is refused.
    with pytest.raises(ValueError, match="other arguments"):
        train(_args(demo_file, tmp_path / "x", checkpoint_dir=str(ck), steps=8, resume=True, extend_from=5, **common),
              log=_quiet)
    with pytest.raises(ValueError, match="extend_from needs resume"):
        train(_args(demo_file, tmp_path / "y", checkpoint_dir=str(ck), steps=8, extend_from=4, **common), log=_quiet)


def test_snapshots_are_bundles_of_the_averaged_weights(demo_file, tmp_path):
    ck = tmp_path / "ck"
    out = tmp_path / "out"
    train(_args(demo_file, out, prefix_steps=0, steps=4, ema_decay=0.9, checkpoint_dir=str(ck), snapshot_every=2),
          log=_quiet)
    snaps = sorted(os.listdir(ck / "snapshots"))
    assert snaps == ["step_000002", "step_000004"]
    for s in snaps:
        validate_manifest(load_manifest(str(ck / "snapshots" / s)), str(ck / "snapshots" / s))
    # The last snapshot holds exactly what the bundle exports (the average after the last step).
    last, exported = _expert_state(str(ck / "snapshots" / snaps[-1])), _expert_state(str(out))
    assert all(torch.equal(last[k], exported[k]) for k in last)
    first = _expert_state(str(ck / "snapshots" / snaps[0]))
    assert not all(torch.equal(first[k], last[k]) for k in last)
    # Each snapshot says how it was trained, so the evaluators give it the same camera.
    with open(ck / "snapshots" / snaps[0] / CONFIG_NAME) as f:
        record = json.load(f)
    assert record["snapshot_step"] == 2 and record["args"]["camera"] == "none"


def test_bf16_autocast_trains_but_exports_float32(demo_file, tmp_path):
    summary = train(_args(demo_file, tmp_path, prefix_steps=0, steps=2, autocast="bf16"), log=_quiet)
    assert np.isfinite(summary["final_loss"]) and summary["args"]["autocast"] == "bf16"
    # (The time embedding's frequency buffer is float64 by design; no tensor is bf16.)
    dtypes = {v.dtype for v in _expert_state(str(tmp_path)).values()} | \
        {v.dtype for v in _prefix_state(str(tmp_path)).values()}
    assert torch.bfloat16 not in dtypes and torch.float32 in dtypes
    assert load_manifest(str(tmp_path))["dtype"] == "float32"


def test_workspace_state_bounds_reach_the_manifest(demo_file, tmp_path):
    train(_args(demo_file, tmp_path, prefix_steps=0, steps=1, state_bounds="workspace"), log=_quiet)
    state = load_manifest(str(tmp_path))["normalization"]["state"]
    assert state == {"q01": [-1.0, -1.0, 0.0, 0.0], "q99": [1.0, 1.0, 1.0, 1.0]}


def test_bad_training_arguments_name_the_argument(demo_file, tmp_path):
    with pytest.raises(ValueError, match="autocast"):
        train(_args(demo_file, tmp_path, autocast="fp8"), log=_quiet)
    with pytest.raises(ValueError, match="state_bounds"):
        train(_args(demo_file, tmp_path, state_bounds="quantiles"), log=_quiet)
    with pytest.raises(ValueError, match="need checkpoint_dir"):
        train(_args(demo_file, tmp_path, checkpoint_every=2), log=_quiet)
    with pytest.raises(ValueError, match="prefix_steps 0"):
        train(_args(demo_file, tmp_path, checkpoint_dir=str(tmp_path / "ck"), resume=True), log=_quiet)


def test_the_chunk_token_expert_reads_every_row_and_keeps_batch_rows_apart():
    trainer = FlowMatchingTrainer(CFG, seed=0)
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for p in trainer.policy.parameters():  # RMSNorm weights start at 0; wake everything up
            p.add_(0.05 * torch.randn(p.shape, generator=g))
        K = torch.randn(CFG.num_layers, 2, CFG.prefix_len, CFG.head_dim, generator=g)
        V = torch.randn(K.shape, generator=g)
        mask = torch.ones(2, CFG.prefix_len, dtype=torch.bool)
        x = torch.randn(2, CFG.horizon, CFG.action_dim, generator=g)
        t = torch.tensor([0.3, 0.7])
        v = trainer.expert(x, t, K, V, mask)
        assert v.shape == (2, CFG.horizon, CFG.action_dim)
        x2 = x.clone()
        x2[0, -1] += 1.0  # the last row of sample 0 only
        v2 = trainer.expert(x2, t, K, V, mask)
        assert not torch.equal(v2[0, 0], v[0, 0])  # one token: the first row sees the last
        assert torch.equal(v2[1], v[1])  # and sample 1 does not see sample 0
