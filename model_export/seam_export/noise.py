"""Per-row initial noise, reproducible bit-for-bit in Python and LibTorch.

Contract
- ``row_noise(seed, H, D)`` = ``torch.randn(H, D, generator=torch.Generator().manual_seed(seed))``:
  CPU, float32, a fresh generator per row, so a row's noise does not depend on the batch.
- ``batch_noise(seeds, H, D)`` stacks row_noise for each seed -> [len(seeds), H, D].
"""

from typing import Sequence

import torch
from torch import Tensor


def row_noise(seed: int, H: int, D: int) -> Tensor:
    return torch.randn(H, D, generator=torch.Generator().manual_seed(seed))


def batch_noise(seeds: Sequence[int], H: int, D: int) -> Tensor:
    return torch.stack([row_noise(int(s), H, D) for s in seeds], dim=0)
