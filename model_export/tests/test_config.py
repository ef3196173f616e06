"""Config registry, analytic parameter counts and FLOP estimates."""

import dataclasses

import pytest

from seam_export.config import CONFIGS, count_params, estimate_flops, get_config
from seam_export.pi05 import split_counts


def test_registry_has_exactly_the_seven_configs():
    assert set(CONFIGS) == {"tiny", "pi05-small", "pi05", "bifurcation", "bifurcation-mlp", "bifurcation-label-mlp",
                            "bifurcation-label-mlp-h50"}
    assert CONFIGS["bifurcation-label-mlp-h50"].horizon == 50 and CONFIGS["bifurcation-label-mlp"].horizon == 30


def test_the_chunk_mlp_config_shares_the_bifurcation_contract():
    import dataclasses

    c, base = CONFIGS["bifurcation-mlp"], CONFIGS["bifurcation"]
    assert c.architecture == "chunk_mlp" and base.architecture == "pi05"
    for field in ("horizon", "action_dim", "real_action_dim", "state_dim", "cameras", "max_tokens", "state_input",
                  "dim_groups", "default_num_steps", "default_execute_steps", "prefix_len"):
        assert getattr(c, field) == getattr(base, field), field
    assert c.num_layers == 1 and c.head_dim >= c.state_dim + c.chunk_mlp_task_dim
    assert 0.9e6 < count_params(c)["total"] < 1.0e6  # the 4 x 512 MLP of the reference ceiling
    with pytest.raises(ValueError, match="state_tokens"):
        dataclasses.replace(c, state_input="discrete_in_prompt").validate()
    with pytest.raises(ValueError, match="architecture"):
        dataclasses.replace(c, architecture="rnn").validate()
    with pytest.raises(ValueError, match="chunk_mlp_task_encoding"):
        dataclasses.replace(c, chunk_mlp_task_encoding="bag").validate()
    label = CONFIGS["bifurcation-label-mlp"]
    assert dataclasses.replace(label, name=c.name, display_name=c.display_name,
                               chunk_mlp_task_encoding=c.chunk_mlp_task_encoding) == c  # only the task encoding differs
    assert count_params(label)["expert"] == count_params(c)["expert"]


def test_bifurcation_sizes():
    c = CONFIGS["bifurcation"]
    assert (c.horizon, c.default_num_steps, c.default_execute_steps) == (30, 10, 10)
    # SEAM's default window M = 20 still fits in the tail after K = 10.
    assert c.horizon - c.default_execute_steps >= 20
    assert (c.real_action_dim, c.state_dim, c.state_input) == (3, 4, "state_tokens")
    assert c.action_dim < 32 and c.real_action_dim <= c.action_dim
    assert c.cameras == ("base_0_rgb",) and c.vision.image_size == 16 and c.tokens_per_image == 1
    assert c.dim_groups == {"position": [0, 1], "gripper": [2]}
    assert c.lm.vocab_size == 259 + 256  # the byte tokenizer's ids, then one per state bin
    assert c.prefix_len == 1 + c.max_tokens
    assert c.action_tokens == "chunk" and c.action_token_count == 1
    assert c.action_token_width == c.horizon * c.action_dim
    # Small enough to commit: a few MB of float32 weights.
    assert count_params(c)["total"] * 4 < 10 * 2**20


def test_a_chunk_token_costs_one_row_of_the_expert():
    # The same model read per step runs H expert rows per velocity evaluation; as one chunk
    # token it runs one (only the in/out projections grow, to H·D wide).
    import dataclasses

    c = CONFIGS["bifurcation"]
    per_step = dataclasses.replace(c, action_tokens="per_step")
    assert estimate_flops(per_step)["expert_step"] > 10 * estimate_flops(c)["expert_step"]
    w = c.expert.width
    assert count_params(c)["expert"] - count_params(per_step)["expert"] == 2 * (c.horizon - 1) * c.action_dim * w + \
        (c.horizon - 1) * c.action_dim
    with pytest.raises(ValueError, match="action_tokens"):
        dataclasses.replace(c, action_tokens="rows").validate()


def test_tiny_sizes(tiny_cfg):
    c = tiny_cfg
    assert (c.vision.width, c.vision.depth, c.vision.mlp_dim, c.vision.num_heads) == (32, 1, 64, 2)
    assert (c.vision.patch_size, c.vision.image_size, c.tokens_per_image) == (14, 56, 16)
    assert (c.lm.width, c.lm.depth, c.lm.mlp_dim, c.lm.num_heads, c.lm.num_kv_heads) == (64, 2, 128, 2, 1)
    assert (c.lm.head_dim, c.lm.vocab_size) == (16, 512)
    assert (c.expert.width, c.expert.depth, c.expert.mlp_dim, c.expert.num_heads, c.expert.head_dim) == (
        32, 2, 64, 2, 16)
    assert c.cameras == ("base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb")
    assert (c.max_tokens, c.horizon, c.action_dim, c.real_action_dim, c.state_dim) == (128, 50, 32, 7, 8)
    assert (c.default_num_steps, c.default_execute_steps) == (10, 10)
    assert c.dim_groups == {"position": [0, 1, 2], "rotation": [3, 4, 5], "gripper": [6]}
    assert c.prefix_len == 3 * 16 + 128
    assert count_params(c)["total"] < 1_000_000


def test_pi05_has_real_sizes():
    c = CONFIGS["pi05"]
    assert c.prefix_len == 968
    assert (c.vision.width, c.vision.depth, c.vision.mlp_dim, c.vision.num_heads) == (1152, 27, 4304, 16)
    assert (c.lm.width, c.lm.depth, c.lm.mlp_dim, c.lm.num_heads, c.lm.head_dim) == (2048, 18, 16384, 8, 256)
    assert c.lm.vocab_size == 257152
    assert (c.expert.width, c.expert.depth, c.expert.mlp_dim, c.expert.num_heads) == (1024, 18, 4096, 8)


@pytest.mark.parametrize("name", sorted(n for n, c in CONFIGS.items() if c.architecture == "pi05"))
def test_expert_shares_depth_and_heads_with_lm(name):
    c = CONFIGS[name]
    assert c.expert.depth == c.lm.depth
    assert (c.expert.num_heads, c.expert.head_dim) == (c.lm.num_heads, c.lm.head_dim)
    assert c.lm.num_kv_heads == c.expert.num_kv_heads == 1


def test_validate_rejects_mismatched_expert_depth(tiny_cfg):
    bad = dataclasses.replace(tiny_cfg, expert=dataclasses.replace(tiny_cfg.expert, depth=3))
    with pytest.raises(ValueError, match="depth"):
        bad.validate()


def test_unknown_config_name():
    with pytest.raises(ValueError, match="unknown config"):
        get_config("pi0")


def test_analytic_count_matches_built_tiny_policy(tiny_cfg, tiny_policy):
    counts = count_params(tiny_cfg)
    prefix, expert = split_counts(tiny_policy)
    assert (prefix, expert) == (counts["prefix"], counts["expert"])
    assert sum(p.numel() for p in tiny_policy.parameters()) == counts["total"]


def test_pi05_param_count_is_about_3_3b():
    total = count_params(CONFIGS["pi05"])["total"]
    assert abs(total - 3.3e9) / 3.3e9 < 0.10
    # Gemma-2B-sized LM including its 257152 x 2048 embedding.
    assert 2.4e9 < count_params(CONFIGS["pi05"])["language_model"] < 2.6e9


def test_pi05_small_is_about_a_twentieth_of_pi05():
    big, small = estimate_flops(CONFIGS["pi05"]), estimate_flops(CONFIGS["pi05-small"])
    for key in ("prefix", "expert_step"):
        ratio = small[key] / big[key]
        assert 1 / 30 < ratio < 1 / 12, (key, ratio)


def test_flops_are_positive_and_sum(tiny_cfg):
    f = estimate_flops(tiny_cfg)
    assert f["prefix"] == f["vision"] + f["projector"] + f["language_model"]
    assert f["chunk"] == f["prefix"] + tiny_cfg.default_num_steps * f["expert_step"]
    assert all(v > 0 for v in f.values())
