"""Reference Euler sampler with VLS guidance: the oracle the C++ runtime must match.

Contract
- Time convention (BUNDLE_FORMAT.md): ``t_i = 1 − i/N`` in float64 for i = 0..N,
  ``dt_i = t_{i+1} − t_i`` (float64), the expert gets ``t`` as a float32 tensor [B] filled with
  t_i, and the Euler candidate is ``x̃ = x + v * dt_i`` (a multiply by the double scalar, then
  an add; PyTorch rounds the scalar to float32 inside the multiply, as LibTorch does).
- VLS (SEAM paper, Algorithm table): the aligned prior ``a_al`` is the tail [B, L, R]
  extended to H rows by repeating its last row; ``M_eff = min(M, L, H)``. After each Euler
  candidate, with ``s = 1 − t_{i+1}`` (float64) and only on rows h < M_eff and the guided dims:
      r = a_al[:, :M_eff, dims] * s
      g = (x̃[:, :M_eff, dims] − r) * (−2.0)
      x[:, :M_eff, dims] = x̃[:, :M_eff, dims] + g * (λ·s)      (λ·s formed in float64)
  Every other entry is the Euler candidate bit-for-bit. λ = 0, M_eff = 0, no tail or no dims
  return exactly the baseline (the correction is skipped, not multiplied by zero).
- ``dims`` index the real action dims (0 ≤ d < R = tail.shape[-1]); the default is all R.
  The tail is in the model's normalized action space.
- ``sample`` never modifies its inputs (noise, K, V, prefix_mask, tail), runs the expert
  under ``torch.no_grad()``, and accepts any callable ``expert(x_t, t, K, V, prefix_mask) -> v``
  (a TorchScript module or a plain Python function). Rows are processed together but the
  algorithm is row-wise: no quantity is shared across rows.
- ``on_step(i, t_i, x_candidate, x_next)`` (optional) is called after every step, for tests.
"""

from dataclasses import dataclass
from typing import Callable, List, Optional, Sequence

import torch
from torch import Tensor

Expert = Callable[[Tensor, Tensor, Tensor, Tensor, Tensor], Tensor]
StepHook = Callable[[int, float, Tensor, Tensor], None]


@dataclass
class VLSParams:
    """VLS guidance settings for one batch. ``tail``: [B, L, R] normalized actions."""

    lam: float
    window: int
    tail: Optional[Tensor]
    dims: Optional[Sequence[int]] = None


def euler_times(num_steps: int) -> List[float]:
    """t_0..t_N as float64 Python floats, t_i = 1 − i/N."""
    if num_steps < 1:
        raise ValueError("num_steps must be >= 1")
    return [1.0 - i / num_steps for i in range(num_steps + 1)]


def aligned_prior(tail: Tensor, horizon: int) -> Tensor:
    """Tail [B, L, R] extended (or cut) to [B, horizon, R] by repeating its last row."""
    b, length, r = tail.shape
    if length == 0:
        raise ValueError("aligned_prior needs a non-empty tail")
    if length >= horizon:
        return tail[:, :horizon].clone()
    pad = tail[:, length - 1 : length].expand(b, horizon - length, r)
    return torch.cat([tail, pad], dim=1)


def euler_candidate(x: Tensor, v: Tensor, dt: float) -> Tensor:
    return x + v * dt


def guided_dims(vls: VLSParams) -> List[int]:
    if vls.tail is None:
        return []
    real = vls.tail.shape[-1]
    dims = list(range(real)) if vls.dims is None else [int(d) for d in vls.dims]
    for d in dims:
        if not 0 <= d < real:
            raise ValueError(f"VLS dim {d} outside the {real} real action dims")
    if len(set(dims)) != len(dims):
        raise ValueError(f"VLS dims repeat: {dims}")
    return dims


def effective_window(vls: VLSParams, horizon: int) -> int:
    if vls.tail is None:
        return 0
    return max(0, min(int(vls.window), vls.tail.shape[1], horizon))


def vls_correct(x_cand: Tensor, prior: Tensor, s: float, lam: float, m_eff: int, dims: Sequence[int]) -> Tensor:
    """The closed-form VLS update of one Euler candidate (a new tensor; inputs untouched)."""
    out = x_cand.clone()
    if lam == 0.0 or m_eff <= 0 or len(dims) == 0:
        return out
    index = torch.tensor(list(dims), dtype=torch.int64)
    block = x_cand[:, :m_eff].index_select(2, index)
    r = prior[:, :m_eff].index_select(2, index).to(x_cand.dtype) * s
    g = (block - r) * -2.0
    out[:, :m_eff, index] = block + g * (lam * s)
    return out


@torch.no_grad()
def sample(
    expert: Expert,
    K: Tensor,
    V: Tensor,
    prefix_mask: Tensor,
    noise: Tensor,
    num_steps: int,
    vls: Optional[VLSParams] = None,
    on_step: Optional[StepHook] = None,
) -> Tensor:
    """Integrate from t = 1 (noise [B, H, D]) to t = 0; returns the chunk [B, H, D]."""
    if noise.dim() != 3:
        raise ValueError("noise must be [B, H, D]")
    b, horizon, _ = noise.shape
    times = euler_times(num_steps)
    guide = vls is not None and vls.tail is not None and vls.lam != 0.0
    dims: List[int] = []
    m_eff = 0
    prior: Optional[Tensor] = None
    if guide:
        assert vls is not None and vls.tail is not None
        if vls.tail.dim() != 3 or vls.tail.shape[0] != b:
            raise ValueError("VLS tail must be [B, L, real_action_dim]")
        dims = guided_dims(vls)
        m_eff = effective_window(vls, horizon)
        guide = m_eff > 0 and len(dims) > 0
        if guide:
            prior = aligned_prior(vls.tail, horizon)
    x = noise.clone()
    for i in range(num_steps):
        t_i, t_next = times[i], times[i + 1]
        t = torch.full((b,), t_i, dtype=torch.float32)
        v = expert(x, t, K, V, prefix_mask)
        x_cand = euler_candidate(x, v, t_next - t_i)
        if guide:
            assert vls is not None and prior is not None
            x_next = vls_correct(x_cand, prior, 1.0 - t_next, float(vls.lam), m_eff, dims)
        else:
            x_next = x_cand
        if on_step is not None:
            on_step(i, t_i, x_cand, x_next)
        x = x_next
    return x
