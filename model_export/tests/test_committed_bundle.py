"""The committed bifurcation bundle (model_export/bundles/bifurcation) is intact and self-consistent."""

import json
import os

import pytest
import torch

from seam_export.config import CONFIGS, count_params
from seam_export.manifest import load_manifest, validate_manifest
from seam_export.prompt import longest_prompt_tokens

BUNDLE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bundles", "bifurcation")
CFG = CONFIGS["bifurcation"]


def _train_config():
    with open(os.path.join(BUNDLE, "train_config.json")) as f:
        return json.load(f)


def test_committed_bundle_matches_its_manifest_checksums():
    validate_manifest(load_manifest(BUNDLE), BUNDLE)


def test_committed_bundle_is_the_bifurcation_config():
    m = load_manifest(BUNDLE)
    counts = count_params(CFG)
    assert m["config"] == "bifurcation"
    assert m["param_count"] == {"prefix": counts["prefix"], "expert": counts["expert"]}
    assert (m["horizon"], m["action_dim"], m["real_action_dim"], m["state_dim"]) == (50, CFG.action_dim, 3, 4)
    assert (m["default_num_steps"], m["default_execute_steps"]) == (10, 10)
    assert m["dim_groups"] == {"position": [0, 1], "gripper": [2]}
    assert m["max_tokens"] == CFG.max_tokens and m["prefix_len"] == CFG.prefix_len
    norm = m["normalization"]
    # Trained stats, not the random-init identity: the position deltas are a few hundredths.
    assert all(0 < hi < 0.1 for hi in norm["actions"]["q99"][:2])
    sizes = sum(os.path.getsize(os.path.join(BUNDLE, m["files"][p]["path"])) for p in ("prefix", "expert"))
    assert sizes < 8 * 2**20


def test_training_record_matches_the_bundle():
    m = load_manifest(BUNDLE)
    config = _train_config()
    assert config["bundle_files"] == m["files"]
    assert config["normalization"] == m["normalization"]
    assert config["model_config"]["name"] == "bifurcation"
    # Every task prompt of the training data fits the token budget with the widest state.
    prompts = [t["prompt"] for t in config["demos"]["tasks"]]
    assert longest_prompt_tokens(prompts, CFG.state_dim, CFG.state_input) <= CFG.max_tokens
    with open(os.path.join(BUNDLE, "train_log.jsonl")) as f:
        records = [json.loads(line) for line in f]
    assert records[-1]["step"] == config["args"]["steps"]
    assert records[-1]["loss"] < records[0]["loss"]


def test_the_committed_training_fit_the_30_minute_cpu_budget():
    # The benchmark's rule: training runs on the 2-core CPU in at most 30 minutes. The record
    # is the trainer's own wall clock over both stages and the export.
    config = _train_config()
    assert set(config["stage_seconds"]) == {"prefix", "flow"}
    assert config["train_seconds"] == pytest.approx(sum(config["stage_seconds"].values()))
    assert config["train_seconds"] <= config["total_seconds"]
    assert config["total_seconds"] <= 30 * 60
    assert config["threads"]["torch_num_threads"] == config["args"]["threads"]


def test_committed_modules_load_and_agree_with_the_manifest():
    m = load_manifest(BUNDLE)
    prefix = torch.jit.load(os.path.join(BUNDLE, m["files"]["prefix"]["path"]))
    expert = torch.jit.load(os.path.join(BUNDLE, m["files"]["expert"]["path"]))
    assert (prefix.max_tokens, prefix.num_cameras, prefix.image_size) == (m["max_tokens"], 1, m["image_size"])
    assert (expert.horizon, expert.action_dim, expert.prefix_len) == (50, m["action_dim"], m["prefix_len"])
