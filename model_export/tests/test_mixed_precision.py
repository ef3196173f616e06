"""bf16 bundles: bf16 weights with openpi's fp32 set, fp32 inputs and outputs, bf16 accuracy."""

import os

import torch

from seam_export.export import export_bundle
from seam_export.manifest import load_manifest, validate_manifest
from seam_export.mixed_precision import cast_for_compute, keeps_fp32

from conftest import SEED


def _load(bundle, part):
    return torch.jit.load(os.path.join(bundle, load_manifest(bundle)["files"][part]["path"]))


def _relative(a, b):
    return ((a - b).norm() / b.norm()).item()


def test_fp32_set_is_openpis():
    for name in (
        "paligemma_with_expert.paligemma.model.language_model.layers.3.input_layernorm.weight",
        "paligemma_with_expert.paligemma.model.language_model.norm.weight",
        "paligemma_with_expert.gemma_expert.model.layers.0.post_attention_layernorm.dense.weight",
        "paligemma_with_expert.gemma_expert.model.norm.dense.bias",
        "paligemma_with_expert.paligemma.model.vision_tower.vision_model.embeddings.patch_embedding.weight",
        "paligemma_with_expert.paligemma.model.vision_tower.vision_model.embeddings.position_embedding.weight",
        "paligemma_with_expert.paligemma.model.vision_tower.vision_model.encoder.layers.1.layer_norm2.bias",
        "action_in_proj.weight",
        "time_mlp_out.bias",
    ):
        assert keeps_fp32(name), name
    for name in (
        "paligemma_with_expert.paligemma.model.language_model.layers.3.mlp.down_proj.weight",
        "paligemma_with_expert.paligemma.model.language_model.embed_tokens.weight",
        "paligemma_with_expert.gemma_expert.model.layers.0.self_attn.q_proj.weight",
        "paligemma_with_expert.paligemma.model.multi_modal_projector.linear.weight",
        "paligemma_with_expert.paligemma.model.vision_tower.vision_model.encoder.layers.1.mlp.fc1.weight",
    ):
        assert not keeps_fp32(name), name


def test_cast_for_compute_leaves_fp32_params_alone(tiny_policy):
    import copy

    policy = cast_for_compute(copy.deepcopy(tiny_policy), torch.bfloat16)
    dtypes = {name: p.dtype for name, p in policy.named_parameters()}
    assert {torch.bfloat16, torch.float32} == set(dtypes.values())
    for name, dtype in dtypes.items():
        assert dtype == (torch.float32 if keeps_fp32(name) else torch.bfloat16), name


def test_bf16_bundle_is_fp32_at_its_boundary_and_close_to_fp32(tmp_path, tiny_bundle, tiny_inputs):
    bundle = str(tmp_path / "bf16")
    export_bundle("tiny", SEED, bundle, dtype="bfloat16", log=lambda _msg: None)
    manifest = load_manifest(bundle)
    validate_manifest(manifest, bundle)
    assert manifest["dtype"] == "bfloat16"
    args = tiny_inputs["images"], tiny_inputs["image_mask"], tiny_inputs["tokens"], tiny_inputs["token_mask"]
    K32, V32, mask32 = _load(tiny_bundle, "prefix")(*args)
    K16, V16, mask16 = _load(bundle, "prefix")(*args)
    assert K16.dtype == V16.dtype == torch.float32
    assert torch.equal(mask16, mask32)
    assert 0 < _relative(K16, K32) < 3e-2 and 0 < _relative(V16, V32) < 3e-2
    expert16 = _load(bundle, "expert")
    assert {p.dtype for p in expert16.parameters()} == {torch.bfloat16, torch.float32}
    x, t = tiny_inputs["x_t"], tiny_inputs["t"]
    v32 = _load(tiny_bundle, "expert")(x, t, K32, V32, mask32)
    v16 = expert16(x, t, K16, V16, mask16)
    assert v16.dtype == torch.float32
    assert 0 < _relative(v16, v32) < 3e-2
    sizes = [os.path.getsize(os.path.join(b, "expert.pt")) for b in (bundle, tiny_bundle)]
    assert sizes[0] < sizes[1]
