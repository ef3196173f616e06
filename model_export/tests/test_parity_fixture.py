"""The C++ parity fixture: layout, dtypes, and that its chunks are what the sampler gives."""

import json
import os

import pytest
import torch

from seam_export.noise import batch_noise
from seam_export.parity_fixture import JSON_NAME, TENSORS_NAME, build_fixture
from seam_export.reference_sampler import VLSParams, sample


@pytest.fixture(scope="module")
def fixture_dir(tiny_bundle, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("parity"))
    build_fixture(tiny_bundle, out)
    return out


def _spec(d):
    with open(os.path.join(d, JSON_NAME)) as f:
        return json.load(f)


def test_parity_json(fixture_dir):
    spec = _spec(fixture_dir)
    assert spec["num_steps"] == 10 and spec["seeds"] == [11, 22, 33]
    cases = spec["cases"]
    assert [c["guidance"] for c in cases] == ["none"] + ["vls"] * 5
    got = [(c["lambda"], c["window"], c["dims"]) for c in cases[1:]]
    all_dims = list(range(7))
    assert got == [(0.1, 20, all_dims), (0.2, 5, all_dims), (0.05, 40, [0, 1, 2]),
                   (0.15, 45, all_dims), (0.0, 20, all_dims)]
    assert all(set(c) == {"name", "guidance", "lambda", "window", "dims"} for c in cases)
    assert len({c["name"] for c in cases}) == len(cases)


def test_parity_tensors_layout(fixture_dir):
    store = torch.jit.load(os.path.join(fixture_dir, TENSORS_NAME))
    buffers = dict(store.named_buffers())
    expected = {
        "images": ((3, 3, 3, 56, 56), torch.float32), "image_mask": ((3, 3), torch.bool),
        "tokens": ((3, 128), torch.int64), "token_mask": ((3, 128), torch.bool),
        "K": ((2, 3, 176, 16), torch.float32), "V": ((2, 3, 176, 16), torch.float32),
        "prefix_mask": ((3, 176), torch.bool), "noise": ((3, 50, 32), torch.float32),
        "tail": ((3, 40, 7), torch.float32),
    }
    expected.update({f"case{i}_chunk": ((3, 50, 32), torch.float32) for i in range(6)})
    assert set(buffers) == set(expected)
    for name, (shape, dtype) in expected.items():
        assert tuple(buffers[name].shape) == shape and buffers[name].dtype == dtype, name
    assert not buffers["image_mask"].all() and not buffers["token_mask"].all()
    assert torch.equal(buffers["noise"], batch_noise([11, 22, 33], 50, 32))


def test_parity_chunks_reproduce(fixture_dir, tiny_bundle):
    store = torch.jit.load(os.path.join(fixture_dir, TENSORS_NAME))
    prefix = torch.jit.load(os.path.join(tiny_bundle, "prefix.pt"))
    expert = torch.jit.load(os.path.join(tiny_bundle, "expert.pt"))
    K, V, mask = prefix(store.images, store.image_mask, store.tokens, store.token_mask)
    assert torch.equal(K, store.K) and torch.equal(V, store.V) and torch.equal(mask, store.prefix_mask)
    previous = sample(expert, K, V, mask, batch_noise([101, 202, 303], 50, 32), 10)
    assert torch.equal(previous[:, 10:, :7], store.tail)
    spec = _spec(fixture_dir)
    for i, case in enumerate(spec["cases"]):
        vls = None
        if case["guidance"] == "vls":
            vls = VLSParams(case["lambda"], case["window"], store.tail, case["dims"])
        chunk = sample(expert, K, V, mask, store.noise, spec["num_steps"], vls)
        assert torch.equal(chunk, getattr(store, f"case{i}_chunk")), case["name"]
    assert torch.equal(store.case5_chunk, store.case0_chunk)  # lambda = 0
    for i in range(1, 5):
        assert not torch.equal(getattr(store, f"case{i}_chunk"), store.case0_chunk)


def test_fixture_for_expert_only_bundle(bundle_factory, tmp_path):
    spec = build_fixture(bundle_factory(parts="expert"), str(tmp_path))
    store = torch.jit.load(os.path.join(str(tmp_path), TENSORS_NAME))
    assert len(spec["cases"]) == 6 and store.K.shape == (2, 3, 176, 16)
    assert torch.equal(store.prefix_mask[:, :48].reshape(3, 3, 16).all(-1), store.image_mask)
