"""Parameter layout, deterministic init, masks/positions, and the wrappers' invariants."""

import math

import pytest
import torch

from seam_export.attention import Rotary, apply_rope, mqa_attention, mqa_attention_cached
from seam_export.expert import ExpertModule
from seam_export.gemma import AdaRMSNorm, RMSNorm
from seam_export.pi05 import Pi05Policy, SinusoidalTimeEmbedding, build_policy
from seam_export.prefix import PrefixModule

PG = "paligemma_with_expert.paligemma."
VM = PG + "model.vision_tower.vision_model."
LM = PG + "model.language_model."
EX = "paligemma_with_expert.gemma_expert.model."


def _prefix(policy, inp):
    return PrefixModule(policy)(inp["images"], inp["image_mask"], inp["tokens"], inp["token_mask"])


# ----------------------------------------------------------------------------- key layout


def test_openpi_key_names_present(tiny_policy, tiny_cfg):
    keys = set(tiny_policy.state_dict().keys())
    expected = [
        VM + "embeddings.patch_embedding.weight",
        VM + "embeddings.patch_embedding.bias",
        VM + "embeddings.position_embedding.weight",
        VM + "post_layernorm.weight",
        VM + "post_layernorm.bias",
        PG + "model.multi_modal_projector.linear.weight",
        PG + "model.multi_modal_projector.linear.bias",
        LM + "embed_tokens.weight",
        LM + "norm.weight",
        PG + "lm_head.weight",
        EX + "norm.dense.weight",
        EX + "norm.dense.bias",
    ]
    for n in range(tiny_cfg.vision.depth):
        for sub in ("layer_norm1", "layer_norm2", "self_attn.q_proj", "self_attn.k_proj",
                    "self_attn.v_proj", "self_attn.out_proj", "mlp.fc1", "mlp.fc2"):
            expected += [f"{VM}encoder.layers.{n}.{sub}.weight", f"{VM}encoder.layers.{n}.{sub}.bias"]
    for n in range(tiny_cfg.lm.depth):
        for sub in ("self_attn.q_proj", "self_attn.k_proj", "self_attn.v_proj", "self_attn.o_proj",
                    "mlp.gate_proj", "mlp.up_proj", "mlp.down_proj", "input_layernorm",
                    "post_attention_layernorm"):
            expected.append(f"{LM}layers.{n}.{sub}.weight")
        for sub in ("self_attn.q_proj", "self_attn.k_proj", "self_attn.v_proj", "self_attn.o_proj",
                    "mlp.gate_proj", "mlp.up_proj", "mlp.down_proj"):
            expected.append(f"{EX}layers.{n}.{sub}.weight")
        for sub in ("input_layernorm.dense", "post_attention_layernorm.dense"):
            expected += [f"{EX}layers.{n}.{sub}.weight", f"{EX}layers.{n}.{sub}.bias"]
    for top in ("action_in_proj", "action_out_proj", "time_mlp_in", "time_mlp_out"):
        expected += [f"{top}.weight", f"{top}.bias"]
    missing = [k for k in expected if k not in keys]
    assert not missing
    assert keys == set(expected), sorted(keys - set(expected))


def test_gemma_linears_have_no_bias_and_adarms_has_no_weight(tiny_policy):
    keys = tiny_policy.state_dict().keys()
    assert not [k for k in keys if (k.startswith(LM) or k.startswith(EX)) and "_proj.bias" in k]
    assert not [k for k in keys if k.startswith(EX) and "layernorm.weight" in k]
    assert EX + "norm.weight" not in keys
    shape = tiny_policy.state_dict()[EX + "layers.0.input_layernorm.dense.weight"].shape
    assert shape == (3 * 32, 32)


def test_lm_head_is_tied_to_embed_tokens(tiny_policy):
    sd = tiny_policy.state_dict()
    assert sd[PG + "lm_head.weight"].data_ptr() == sd[LM + "embed_tokens.weight"].data_ptr()


def test_expert_only_policy_allocates_no_prefix(tiny_cfg):
    policy = Pi05Policy(tiny_cfg, parts=("expert",))
    keys = list(policy.state_dict().keys())
    assert keys and not [k for k in keys if k.startswith(PG)]
    with pytest.raises(ValueError):
        PrefixModule(policy)
    ExpertModule(policy)


# ----------------------------------------------------------------------------- init


def test_init_rules(tiny_policy, tiny_cfg):
    w = tiny_cfg.expert.width
    for name, m in tiny_policy.named_modules():
        if isinstance(m, AdaRMSNorm):
            bias = m.dense.bias
            assert torch.equal(bias[: 2 * w], torch.zeros(2 * w)), name
            assert torch.equal(bias[2 * w:], torch.ones(w)), name
            assert 0.015 < m.dense.weight.std().item() < 0.025, name
        elif isinstance(m, RMSNorm):
            assert torch.equal(m.weight, torch.zeros_like(m.weight)), name
        elif isinstance(m, torch.nn.LayerNorm):
            assert torch.equal(m.weight, torch.ones_like(m.weight)) and not m.bias.any(), name
        elif isinstance(m, torch.nn.Linear) and m.bias is not None and not name.endswith("dense"):
            assert not m.bias.any(), name
    emb = tiny_policy.state_dict()[LM + "embed_tokens.weight"]
    assert abs(emb.std().item() - 0.02) < 0.002


def test_same_seed_same_weights_other_seed_differs(tiny_cfg, tiny_policy):
    from conftest import SEED

    again = build_policy(tiny_cfg, SEED).state_dict()
    other = build_policy(tiny_cfg, SEED + 1).state_dict()
    ref = tiny_policy.state_dict()
    assert again.keys() == ref.keys()
    assert all(torch.equal(again[k], ref[k]) for k in ref)
    random_keys = [k for k in ref if ref[k].std() > 0 and not k.endswith("dense.bias")]
    differ = [k for k in random_keys if not torch.equal(other[k], ref[k])]
    assert len(random_keys) > 40 and differ == random_keys


def test_expert_weights_do_not_depend_on_parts(tiny_cfg, tiny_policy):
    from conftest import SEED

    only = build_policy(tiny_cfg, SEED, parts=("expert",)).state_dict()
    full = tiny_policy.state_dict()
    assert all(torch.equal(only[k], full[k]) for k in only)


# ----------------------------------------------------------------------------- blocks


def test_rmsnorm_formula():
    norm = RMSNorm(4)
    with torch.no_grad():
        norm.weight.copy_(torch.tensor([0.0, 1.0, -0.5, 2.0]))
    x = torch.tensor([[1.0, -2.0, 3.0, 0.5]])
    ms = (1 + 4 + 9 + 0.25) / 4
    expected = x / math.sqrt(ms + 1e-6) * torch.tensor([1.0, 2.0, 0.5, 3.0])
    assert torch.allclose(norm(x), expected, atol=1e-6)


def test_adarms_scale_shift_gate():
    norm = AdaRMSNorm(2)
    with torch.no_grad():
        norm.dense.weight.zero_()
        norm.dense.bias.copy_(torch.tensor([0.5, 1.0, 0.1, -0.2, 3.0, 4.0]))
    x = torch.tensor([[[3.0, 4.0]]])
    y, gate = norm(x, torch.zeros(1, 2))
    rms = x / math.sqrt(12.5 + 1e-6)
    assert torch.allclose(y, rms * torch.tensor([1.5, 2.0]) + torch.tensor([0.1, -0.2]), atol=1e-6)
    assert torch.equal(gate, torch.tensor([[[3.0, 4.0]]]))


def test_time_embedding_formula():
    emb = SinusoidalTimeEmbedding(8)(torch.tensor([0.375]))  # exact in float32
    periods = [4e-3 * (4.0 / 4e-3) ** (i / 3) for i in range(4)]
    expected = [math.sin(2 * math.pi * 0.375 / p) for p in periods]
    expected += [math.cos(2 * math.pi * 0.375 / p) for p in periods]
    assert emb.dtype == torch.float32
    assert torch.allclose(emb[0], torch.tensor(expected), atol=1e-6)


def test_rope_is_split_half_rotation():
    rot = Rotary(4, theta=10000.0)
    cos, sin = rot.cos_sin(torch.tensor([[3]]))
    x = torch.tensor([[[1.0, 2.0, 3.0, 4.0]]])
    a0, a1 = 3.0, 3.0 / 100.0  # inv_freq = [1, 1/100]
    expected = torch.tensor([
        1 * math.cos(a0) - 3 * math.sin(a0), 2 * math.cos(a1) - 4 * math.sin(a1),
        3 * math.cos(a0) + 1 * math.sin(a0), 4 * math.cos(a1) + 2 * math.sin(a1)])
    assert torch.allclose(apply_rope(x, cos, sin)[0, 0], expected, atol=1e-5)


def _naive_attention(q, k, v, key_mask, scale):
    """Per-head loop over concatenated keys with a boolean mask (independent reference)."""
    b, s, nh, hd = q.shape
    out = torch.zeros(b, s, nh, hd)
    for bi in range(b):
        for h in range(nh):
            scores = (q[bi, :, h] @ k[bi].T) * scale
            scores[:, ~key_mask[bi]] = float("-inf")
            out[bi, :, h] = torch.softmax(scores, -1) @ v[bi]
    return out.reshape(b, s, nh * hd)


def test_mqa_kernels_match_naive_reference():
    g = torch.Generator().manual_seed(0)
    q = torch.randn(2, 5, 3, 4, generator=g)
    kc, vc = torch.randn(2, 7, 4, generator=g), torch.randn(2, 7, 4, generator=g)
    kn, vn = torch.randn(2, 5, 4, generator=g), torch.randn(2, 5, 4, generator=g)
    cmask = torch.tensor([[True, False, True, True, False, True, True], [False] * 6 + [True]])
    ref = _naive_attention(q, torch.cat([kc, kn], 1), torch.cat([vc, vn], 1),
                           torch.cat([cmask, torch.ones(2, 5, dtype=torch.bool)], 1), 0.5)
    got = mqa_attention_cached(q, kc, vc, cmask, kn, vn, 0.5)
    assert torch.allclose(got, ref, atol=1e-5)
    got2 = mqa_attention(q, kc, vc, cmask, 0.5)
    assert torch.allclose(got2, _naive_attention(q, kc, vc, cmask, 0.5), atol=1e-5)


def test_all_masked_row_gives_no_nan(tiny_policy, tiny_inputs):
    inp = dict(tiny_inputs)
    inp["image_mask"] = torch.zeros_like(inp["image_mask"])
    inp["token_mask"] = torch.zeros_like(inp["token_mask"])
    K, V, mask = _prefix(tiny_policy, inp)
    assert not mask.any()
    assert torch.isfinite(K).all() and torch.isfinite(V).all()
    v = ExpertModule(tiny_policy)(inp["x_t"], inp["t"], K, V, mask)
    assert torch.isfinite(v).all()


# ----------------------------------------------------------------------------- prefix


def test_prefix_shapes_and_mask_layout(tiny_policy, tiny_inputs, tiny_cfg):
    K, V, mask = _prefix(tiny_policy, tiny_inputs)
    L, P, hd = tiny_cfg.num_layers, tiny_cfg.prefix_len, tiny_cfg.head_dim
    assert K.shape == V.shape == (L, 3, P, hd) and K.dtype == torch.float32
    assert mask.shape == (3, P) and mask.dtype == torch.bool
    n = tiny_cfg.tokens_per_image
    expected = torch.cat([tiny_inputs["image_mask"].repeat_interleave(n, dim=1), tiny_inputs["token_mask"]], 1)
    assert torch.equal(mask, expected)


def test_masked_camera_and_padding_do_not_leak(tiny_policy, tiny_inputs):
    K, V, mask = _prefix(tiny_policy, tiny_inputs)
    inp = dict(tiny_inputs)
    inp["images"] = tiny_inputs["images"].clone()
    inp["images"][1, 2] = torch.rand_like(inp["images"][1, 2])  # camera 2 of row 1 is masked
    inp["tokens"] = tiny_inputs["tokens"].clone()
    inp["tokens"][0, 12:] = 5  # padding of row 0
    K2, V2, mask2 = _prefix(tiny_policy, inp)
    assert torch.equal(mask, mask2)
    m = mask[None, :, :, None]
    assert torch.allclose(K * m, K2 * m, atol=1e-6) and torch.allclose(V * m, V2 * m, atol=1e-6)
    expert = ExpertModule(tiny_policy)
    v1 = expert(tiny_inputs["x_t"], tiny_inputs["t"], K, V, mask)
    v2 = expert(tiny_inputs["x_t"], tiny_inputs["t"], K2, V2, mask2)
    assert torch.allclose(v1, v2, atol=1e-6)


def test_positions_skip_padding(tiny_policy, tiny_cfg):
    """Padding inside the sequence changes nothing: same K/V and velocity as a compact prefix."""
    lm = tiny_policy.paligemma_with_expert.paligemma.model.language_model
    g = torch.Generator().manual_seed(3)
    compact = torch.randn(1, 6, tiny_cfg.lm.width, generator=g)
    padded = torch.randn(1, 10, tiny_cfg.lm.width, generator=g)
    keep = torch.tensor([[True, False, True, True, False, False, True, True, True, False]])
    padded[0, keep[0]] = compact[0]
    Kc, Vc = lm.kv_cache(compact, torch.ones(1, 6, dtype=torch.bool))
    Kp, Vp = lm.kv_cache(padded, keep)
    assert torch.allclose(Kp[:, :, keep[0]], Kc, atol=1e-5) and torch.allclose(Vp[:, :, keep[0]], Vc, atol=1e-5)
    expert = ExpertModule(tiny_policy)  # P is read from the tensors, not from prefix_len
    x = torch.randn(1, tiny_cfg.horizon, tiny_cfg.action_dim, generator=g)
    t = torch.tensor([0.4])
    vc = expert(x, t, Kc, Vc, torch.ones(1, 6, dtype=torch.bool))
    vp = expert(x, t, Kp, Vp, keep)
    assert torch.allclose(vc, vp, atol=1e-5)


# ----------------------------------------------------------------------------- expert


def test_expert_depends_on_inputs(tiny_policy, tiny_inputs):
    """Guards against a degenerate init (e.g. zero gates): the prefix and t both matter."""
    K, V, mask = _prefix(tiny_policy, tiny_inputs)
    expert = ExpertModule(tiny_policy)
    x, t = tiny_inputs["x_t"], tiny_inputs["t"]
    v = expert(x, t, K, V, mask)
    assert (expert(x, t, torch.zeros_like(K), torch.zeros_like(V), mask) - v).abs().max() > 1e-3
    assert (expert(x, t * 0.5, K, V, mask) - v).abs().max() > 1e-6
    assert (expert(x * 0.5, t, K, V, mask) - v).abs().max() > 1e-2


def test_expert_is_differentiable_and_leaves_cache_alone(tiny_policy, tiny_inputs):
    K, V, mask = _prefix(tiny_policy, tiny_inputs)
    K0, V0 = K.clone(), V.clone()
    x = tiny_inputs["x_t"].clone().requires_grad_(True)
    v = ExpertModule(tiny_policy)(x, tiny_inputs["t"], K, V, mask)
    (grad,) = torch.autograd.grad((v * torch.randn_like(v)).sum(), x)
    assert grad.shape == x.shape and grad.abs().sum() > 0
    assert torch.equal(K, K0) and torch.equal(V, V0)
    assert not any(p.requires_grad for p in tiny_policy.parameters())


def test_rows_are_independent(tiny_policy, tiny_inputs):
    K, V, mask = _prefix(tiny_policy, tiny_inputs)
    expert = ExpertModule(tiny_policy)
    v = expert(tiny_inputs["x_t"], tiny_inputs["t"], K, V, mask)
    for b in range(3):
        one = {k: val[b : b + 1] for k, val in tiny_inputs.items()}
        Kb, Vb, mb = _prefix(tiny_policy, one)
        assert torch.allclose(Kb, K[:, b : b + 1], atol=1e-6)
        vb = expert(one["x_t"], one["t"], Kb, Vb, mb)
        assert torch.allclose(vb, v[b : b + 1], atol=1e-6)
    x2 = tiny_inputs["x_t"].clone()
    x2[1] = torch.randn_like(x2[1])
    v2 = expert(x2, tiny_inputs["t"], K, V, mask)
    assert torch.allclose(v2[[0, 2]], v[[0, 2]], atol=1e-6)
    assert not torch.allclose(v2[1], v[1])


def test_wrappers_reject_bad_shapes(tiny_policy, tiny_inputs):
    K, V, mask = _prefix(tiny_policy, tiny_inputs)
    expert = ExpertModule(tiny_policy)
    with pytest.raises(RuntimeError, match="x_t"):
        expert(tiny_inputs["x_t"][:, :-1], tiny_inputs["t"], K, V, mask)
    with pytest.raises(RuntimeError, match="K must"):
        expert(tiny_inputs["x_t"], tiny_inputs["t"], K[:1], V[:1], mask)
    bad = dict(tiny_inputs)
    bad["tokens"] = tiny_inputs["tokens"][:, :-1]
    with pytest.raises(RuntimeError, match="tokens"):
        _prefix(tiny_policy, bad)
