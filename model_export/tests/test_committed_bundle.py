"""The committed bifurcation bundles (model_export/bundles/bifurcation*: the served policy and the
second geometry kept for the side-by-side) are intact and self-consistent."""

import json
import os

import pytest
import torch

from seam_export.config import CONFIGS, count_params
from seam_export.manifest import load_manifest, validate_manifest
from seam_export.prompt import longest_prompt_tokens

BUNDLES_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bundles")
BUNDLES = sorted(name for name in os.listdir(BUNDLES_DIR) if name.startswith("bifurcation"))
# The committed policies are bifurcation configs (docs/benchmark.md): π0.5's layer structure at
# toy size, or π0.5's contract around an MLP, at H = 30 or the paper's H = 50. All share the
# task contract.
BIFURCATION_CONFIGS = ("bifurcation", "bifurcation-mlp", "bifurcation-label-mlp", "bifurcation-label-mlp-h50")


@pytest.fixture(params=BUNDLES)
def bundle(request):
    return os.path.join(BUNDLES_DIR, request.param)


def _cfg(bundle):
    return CONFIGS[load_manifest(bundle)["config"]]


def _train_config(bundle):
    with open(os.path.join(bundle, "train_config.json")) as f:
        return json.load(f)


def test_the_served_bundle_is_committed():
    assert "bifurcation" in BUNDLES


def test_committed_bundle_matches_its_manifest_checksums(bundle):
    validate_manifest(load_manifest(bundle), bundle)


def test_committed_bundle_is_a_bifurcation_config(bundle):
    m = load_manifest(bundle)
    CFG = _cfg(bundle)
    counts = count_params(CFG)
    assert m["config"] in BIFURCATION_CONFIGS
    assert m["param_count"] == {"prefix": counts["prefix"], "expert": counts["expert"]}
    assert m["horizon"] == CFG.horizon and CFG.horizon in (30, 50)
    assert (m["action_dim"], m["real_action_dim"], m["state_dim"]) == (CFG.action_dim, 3, 4)
    assert (m["default_num_steps"], m["default_execute_steps"]) == (10, 10)
    assert m["dim_groups"] == {"position": [0, 1], "gripper": [2]}
    assert m["max_tokens"] == CFG.max_tokens and m["prefix_len"] == CFG.prefix_len
    norm = m["normalization"]
    # Trained stats, not the random-init identity: the position deltas are a few hundredths.
    assert all(0 < hi < 0.1 for hi in norm["actions"]["q99"][:2])
    # The state's bounds are the simulator's workspace, so no reachable state saturates a bin.
    assert norm["state"] == {"q01": [-1.0, -1.0, 0.0, 0.0], "q99": [1.0, 1.0, 1.0, 1.0]}
    sizes = sum(os.path.getsize(os.path.join(bundle, m["files"][p]["path"])) for p in ("prefix", "expert"))
    assert sizes < 10 * 2**20


def test_training_record_matches_the_bundle(bundle):
    m = load_manifest(bundle)
    CFG = _cfg(bundle)
    config = _train_config(bundle)
    assert config["bundle_files"] == m["files"]
    assert config["normalization"] == m["normalization"]
    assert config["model_config"]["name"] == m["config"]
    # Every task prompt of the training data fits the token budget with the widest state.
    prompts = [t["prompt"] for t in config["demos"]["tasks"]]
    assert longest_prompt_tokens(prompts, CFG.state_dim, CFG.state_input) <= CFG.max_tokens
    with open(os.path.join(bundle, "train_log.jsonl")) as f:
        records = [json.loads(line) for line in f]
    assert records[-1]["step"] == config["args"]["steps"]
    assert records[-1]["loss"] < records[0]["loss"]


def test_the_committed_training_fit_the_2_hour_cpu_budget(bundle):
    # The benchmark's rule: training runs on the 2-core CPU in at most 2 hours. The record is
    # the trainer's own wall clock (summed over resumed and extended pieces) plus the export.
    config = _train_config(bundle)
    assert set(config["stage_seconds"]) == {"flow"}
    assert config["train_seconds"] == pytest.approx(sum(config["stage_seconds"].values()))
    assert config["train_seconds"] <= config["total_seconds"]
    assert config["total_seconds"] <= 2 * 3600
    assert config["threads"]["torch_num_threads"] == config["args"]["threads"]
    assert config["args"]["autocast"] == "bf16" and config["args"]["state_bounds"] == "workspace"


def test_the_bundle_is_the_checkpoint_its_development_curve_picked(bundle):
    # Checkpoints are picked on development seeds only (closed_loop's seed_base + e, disjoint
    # from seam-eval's hashed seeds), and the curve is kept beside the bundle.
    with open(os.path.join(bundle, "training_curve.json")) as f:
        curve = json.load(f)
    steps = [p["step"] for p in curve["points"]]
    assert steps == sorted(steps) and len(steps) >= 5 and steps[-1] == _train_config(bundle)["args"]["steps"]
    assert curve["seed_base"] >= 1_000_000 and curve["episodes_per_task"] >= 20
    assert all(len(p["per_task"]) == 10 for p in curve["points"])
    best = max(p["success_pct"] for p in curve["points"])
    chosen = next(p for p in curve["points"] if p["step"] == curve["selected_step"])
    assert chosen["success_pct"] == best


def test_committed_modules_load_and_agree_with_the_manifest(bundle):
    m = load_manifest(bundle)
    prefix = torch.jit.load(os.path.join(bundle, m["files"]["prefix"]["path"]))
    expert = torch.jit.load(os.path.join(bundle, m["files"]["expert"]["path"]))
    assert (prefix.max_tokens, prefix.num_cameras, prefix.image_size) == (m["max_tokens"], 1, m["image_size"])
    assert (expert.horizon, expert.action_dim, expert.prefix_len) == (m["horizon"], m["action_dim"], m["prefix_len"])
