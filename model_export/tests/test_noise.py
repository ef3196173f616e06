"""Per-row noise: defined by the seed alone."""

import torch

from seam_export.noise import batch_noise, row_noise


def test_row_noise_is_the_documented_expression():
    expected = torch.randn(50, 32, generator=torch.Generator().manual_seed(11))
    got = row_noise(11, 50, 32)
    assert got.dtype == torch.float32 and got.shape == (50, 32)
    assert torch.equal(got, expected)


def test_row_noise_ignores_global_rng_and_batch():
    torch.manual_seed(0)
    a = row_noise(22, 50, 32)
    torch.randn(100)
    assert torch.equal(a, row_noise(22, 50, 32))
    batch = batch_noise([11, 22, 33], 50, 32)
    assert torch.equal(batch[1], a)
    assert not torch.equal(batch[0], batch[1])
