"""Reference sampler: Euler time convention and VLS against hand-computed numbers."""

import numpy as np
import pytest
import torch

from seam_export.expert import ExpertModule
from seam_export.noise import batch_noise
from seam_export.prefix import PrefixModule
from seam_export.reference_sampler import VLSParams, aligned_prior, euler_times, sample, vls_correct

B, H, D, R = 2, 6, 4, 3
DUMMY = torch.zeros(1)


def constant_expert(c):
    def f(x, t, K, V, mask):
        return torch.full_like(x, c)
    return f


def point_mass_expert(mu):
    """Exact velocity of the flow toward the single action chunk mu: v = (x − mu)/t."""
    def f(x, t, K, V, mask):
        return (x - mu) / t[:, None, None]
    return f


def run(expert, noise, steps, vls=None, hook=None):
    return sample(expert, DUMMY, DUMMY, DUMMY, noise, steps, vls, on_step=hook)


def test_time_grid_and_t_tensor():
    seen = []

    def f(x, t, K, V, mask):
        seen.append(t.clone())
        return torch.zeros_like(x)

    run(f, torch.zeros(B, H, D), 10)
    assert euler_times(4) == [1.0, 0.75, 0.5, 0.25, 0.0]
    assert len(seen) == 10
    for i, t in enumerate(seen):
        assert t.dtype == torch.float32 and t.shape == (B,)
        assert torch.equal(t, torch.full((B,), 1.0 - i / 10, dtype=torch.float32))


def test_baseline_constant_velocity_is_plain_euler():
    noise = torch.randn(B, H, D)
    out = run(constant_expert(0.3), noise, 5)
    x = noise.clone()
    for i in range(5):
        x = x + torch.full_like(x, 0.3) * ((1 - (i + 1) / 5) - (1 - i / 5))
    assert torch.equal(out, x)
    assert torch.allclose(out, noise - 0.3, atol=1e-6)


def test_vls_hand_computed_two_steps():
    noise = torch.ones(1, H, D)
    tail = torch.full((1, 4, R), 0.4)
    steps = {}
    out = run(constant_expert(0.5), noise, 2, VLSParams(lam=0.1, window=2, tail=tail),
              hook=lambda i, t, cand, nxt: steps.__setitem__(i, (cand.clone(), nxt.clone())))
    # step 0: t 1 -> 0.5, candidate 1 - 0.5*0.5 = 0.75; s = 0.5, r = 0.2, g = -1.1
    cand0, x1 = steps[0]
    assert torch.allclose(cand0, torch.full_like(cand0, 0.75))
    assert torch.allclose(x1[0, :2, :R], torch.full((2, R), 0.695), atol=1e-7)
    # step 1: t 0.5 -> 0, candidate 0.695 - 0.25 = 0.445; s = 1, r = 0.4, g = -0.09
    assert torch.allclose(out[0, :2, :R], torch.full((2, R), 0.436), atol=1e-6)
    # outside rows < 2 or outside the real dims: plain Euler 1 - 0.5 = 0.5
    assert torch.equal(out[0, 2:], torch.full((H - 2, D), 0.5))
    assert torch.equal(out[0, :, R:], torch.full((H, D - R), 0.5))


def test_vls_full_loop_matches_float64_recursion():
    g = torch.Generator().manual_seed(0)
    mu = torch.randn(B, H, D, generator=g)
    noise = torch.randn(B, H, D, generator=g)
    tail = torch.randn(B, 4, R, generator=g)
    lam, window, dims, n = 0.15, 3, [0, 2], 10
    out = run(point_mass_expert(mu), noise, n, VLSParams(lam, window, tail, dims))
    base = run(point_mass_expert(mu), noise, n)
    assert torch.allclose(base, mu, atol=1e-5)  # Euler is exact on this field

    x, m, a = noise.double().numpy().copy(), mu.double().numpy(), tail.double().numpy()
    for i in range(n):
        t, t1 = 1 - i / n, 1 - (i + 1) / n
        x = x + (t1 - t) * (x - m) / t
        s = 1 - t1
        for d in dims:
            blk = x[:, :window, d]
            x[:, :window, d] = blk + lam * s * (-2.0) * (blk - s * a[:, :window, d])
    assert np.allclose(out.double().numpy(), x, atol=1e-5)
    guided = torch.zeros(B, H, D, dtype=torch.bool)
    guided[:, :window, dims] = True
    assert (out[guided] - base[guided]).abs().min() > 1e-4  # the guidance did something
    assert torch.equal(out[~guided], base[~guided])  # elementwise field: unguided untouched


def test_aligned_prior_repeats_last_row():
    tail = torch.arange(2 * 3 * R, dtype=torch.float32).reshape(2, 3, R)
    prior = aligned_prior(tail, 5)
    assert prior.shape == (2, 5, R)
    assert torch.equal(prior[:, :3], tail)
    assert torch.equal(prior[:, 3], tail[:, 2]) and torch.equal(prior[:, 4], tail[:, 2])
    assert torch.equal(aligned_prior(tail, 2), tail[:, :2])


def test_window_is_clamped_to_tail_length():
    noise = torch.randn(B, H, D)
    tail = torch.randn(B, 3, R)
    f = point_mass_expert(torch.zeros(B, H, D))
    wide = run(f, noise, 4, VLSParams(0.2, 60, tail))
    exact = run(f, noise, 4, VLSParams(0.2, 3, tail))
    assert torch.equal(wide, exact)
    assert torch.equal(wide[:, 3:], run(f, noise, 4)[:, 3:])


def test_vls_correct_formula_and_untouched_entries():
    x = torch.randn(B, H, D)
    prior = torch.randn(B, H, R)
    out = vls_correct(x, prior, 0.3, 0.2, 2, [1])
    r = prior[:, :2, 1] * 0.3
    expected = x[:, :2, 1] + ((x[:, :2, 1] - r) * -2.0) * (0.2 * 0.3)
    assert torch.equal(out[:, :2, 1], expected)
    mask = torch.ones(B, H, D, dtype=torch.bool)
    mask[:, :2, 1] = False
    assert torch.equal(out[mask], x[mask])


@pytest.fixture(scope="module")
def real_setup(tiny_policy, tiny_inputs):
    K, V, mask = PrefixModule(tiny_policy)(
        tiny_inputs["images"], tiny_inputs["image_mask"], tiny_inputs["tokens"], tiny_inputs["token_mask"])
    expert = ExpertModule(tiny_policy)
    noise = batch_noise([1, 2, 3], 50, 32)
    tail = sample(expert, K, V, mask, batch_noise([4, 5, 6], 50, 32), 10)[:, 10:, :7]
    return expert, K, V, mask, noise, tail


def test_lambda_zero_and_no_tail_are_bit_identical(real_setup):
    expert, K, V, mask, noise, tail = real_setup
    base = sample(expert, K, V, mask, noise, 10)
    assert torch.equal(sample(expert, K, V, mask, noise, 10, VLSParams(0.0, 20, tail)), base)
    assert torch.equal(sample(expert, K, V, mask, noise, 10, VLSParams(0.1, 20, None)), base)
    assert torch.equal(sample(expert, K, V, mask, noise, 10, VLSParams(0.1, 0, tail)), base)
    assert torch.equal(sample(expert, K, V, mask, noise, 10, VLSParams(0.1, 20, tail, [])), base)
    assert not torch.equal(sample(expert, K, V, mask, noise, 10, VLSParams(0.1, 20, tail)), base)


def test_unguided_entries_keep_euler_candidate(real_setup):
    expert, K, V, mask, noise, tail = real_setup
    window, dims = 5, [0, 1, 2]
    guided = torch.zeros(3, 50, 32, dtype=torch.bool)
    guided[:, :window, dims] = True
    checked = []

    def hook(i, t, cand, nxt):
        assert torch.equal(nxt[~guided], cand[~guided])
        if i > 0:
            assert not torch.equal(nxt[guided], cand[guided])
        checked.append(i)

    noise0, tail0 = noise.clone(), tail.clone()
    sample(expert, K, V, mask, noise, 10, VLSParams(0.2, window, tail, dims), on_step=hook)
    assert checked == list(range(10))
    assert torch.equal(noise, noise0) and torch.equal(tail, tail0)


def test_bad_dims_rejected(real_setup):
    expert, K, V, mask, noise, tail = real_setup
    with pytest.raises(ValueError, match="outside"):
        sample(expert, K, V, mask, noise, 10, VLSParams(0.1, 20, tail, [7]))
