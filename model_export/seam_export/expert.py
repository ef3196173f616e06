"""ExpertModule: the expert.pt program, (x_t, t, K/V cache) -> velocity; plus fault variants.

Contract (BUNDLE_FORMAT.md, "expert.pt")
- ``forward(x_t [B, H, D] f32, t [B] f32, K, V [num_layers, B, P, head_dim] f32,
  prefix_mask [B, P] bool) -> v [B, H, D] f32``, v = eps − x0 under
  x_t = (1 − t)·x0 + t·eps.
- Computation: tokens = action_in_proj(x_t) (config ``action_tokens`` "per_step": one token
  per row, H tokens; "chunk": x_t flattened to one [H·D] token, and v reshaped back); cond = swish(time_mlp_out(swish(time_mlp_in(
  sinusoidal(t))))); suffix positions = (number of valid prefix tokens) + 0..H−1; the expert
  stack attends to valid prefix tokens and all action tokens; v = action_out_proj(final
  adaRMS norm).
- Never writes to K or V (only reads / views them); differentiable w.r.t. x_t (parameters are
  frozen by the exporter, so autograd tracks only the inputs); row b of v depends only on row b
  of the inputs.
- ``conditioning(t [B]) -> [2·num_layers + 1, B, 3·width] f32`` (every adaRMS modulation; a
  function of t only) and ``velocity_conditioned(x_t, t, modulations, K, V, prefix_mask)``,
  with modulations of batch B or 1, equal forward() when given conditioning(t): the server
  caches the modulations per denoising time (optional methods; older bundles lack them).
- Int attributes: ``num_layers``, ``head_dim``, ``prefix_len``, ``horizon``, ``action_dim``.
- Inputs of the wrong rank / size raise a RuntimeError naming the tensor.
- Fault variants for the runtime's tests (same attributes, parameters and signature):
  ``RaisingExpertModule`` always raises RuntimeError("injected fault");
  ``BadShapeExpertModule`` returns the velocity's first H−1 rows, [B, H−1, D].
"""

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .contract import check_expert_inputs
from .pi05 import Pi05Policy

FAULTS = ("none", "raise", "bad-shape")


class ExpertModule(nn.Module):
    def __init__(self, policy: Pi05Policy):
        super().__init__()
        if not policy.has("expert"):
            raise ValueError("ExpertModule needs a policy built with the 'expert' part")
        cfg = policy.cfg
        self.action_in_proj = policy.action_in_proj
        self.action_out_proj = policy.action_out_proj
        self.time_mlp_in = policy.time_mlp_in
        self.time_mlp_out = policy.time_mlp_out
        self.time_embedding = policy.time_embedding
        self.gemma_expert = policy.paligemma_with_expert.gemma_expert.model
        self.num_layers = cfg.num_layers
        self.head_dim = cfg.head_dim
        self.prefix_len = cfg.prefix_len
        self.horizon = cfg.horizon
        self.action_dim = cfg.action_dim
        self.chunk_token = cfg.action_tokens == "chunk"

    @torch.jit.export
    def conditioning(self, t: Tensor) -> Tensor:
        """Every adaRMS modulation for times t [B]: [2·num_layers + 1, B, 3·width] float32.
        It depends on t only, so the server computes it once per denoising time and passes
        it to velocity_conditioned at every step that uses that time."""
        if t.dim() != 1:
            raise RuntimeError("t must be [B]")
        cond = F.silu(self.time_mlp_out(F.silu(self.time_mlp_in(self.time_embedding(t)))))
        return self.gemma_expert.conditioning(cond).to(torch.float32)

    @torch.jit.export
    def velocity_conditioned(self, x_t: Tensor, t: Tensor, modulations: Tensor, K: Tensor, V: Tensor,
                             prefix_mask: Tensor) -> Tensor:
        """forward() with conditioning(t) given: modulations [2·num_layers + 1, B or 1, 3·width]
        (a batch of 1 is broadcast over the rows)."""
        check_expert_inputs(x_t, t, K, V, prefix_mask, self.horizon, self.action_dim, self.num_layers, self.head_dim)
        return self.velocity_modulated(x_t, modulations, K, V, prefix_mask)

    def velocity_modulated(self, x_t: Tensor, modulations: Tensor, K: Tensor, V: Tensor, prefix_mask: Tensor) -> Tensor:
        b, h, d = x_t.shape[0], x_t.shape[1], x_t.shape[2]
        if modulations.dim() != 3 or modulations.shape[0] != 2 * self.num_layers + 1:
            raise RuntimeError("modulations must be [2*num_layers+1, B, 3*width]")
        if modulations.shape[1] != b:
            if modulations.shape[1] != 1:
                raise RuntimeError("modulations must have batch B or 1")
            modulations = modulations.expand(modulations.shape[0], b, modulations.shape[2])
        mask = prefix_mask.to(torch.bool)
        if self.chunk_token:
            tokens = self.action_in_proj(x_t.reshape(b, 1, h * d))
        else:
            tokens = self.action_in_proj(x_t)
        n = tokens.shape[1]
        num_valid = mask.to(torch.int64).sum(dim=1)
        positions = num_valid[:, None] + torch.arange(n, dtype=torch.int64, device=x_t.device)[None, :]
        # The modulations enter the norms in float32 (the adaRMS dense stays float32 under a
        # bf16 cast, as in openpi), whatever dtype they were computed in.
        hidden = self.gemma_expert.forward_modulated(tokens, modulations, positions, K, V, mask)
        v = self.action_out_proj(hidden)
        if self.chunk_token:
            v = v.reshape(b, h, d)
        return v

    def velocity(self, x_t: Tensor, t: Tensor, K: Tensor, V: Tensor, prefix_mask: Tensor) -> Tensor:
        check_expert_inputs(x_t, t, K, V, prefix_mask, self.horizon, self.action_dim, self.num_layers, self.head_dim)
        return self.velocity_modulated(x_t, self.conditioning(t), K, V, prefix_mask)

    def forward(self, x_t: Tensor, t: Tensor, K: Tensor, V: Tensor, prefix_mask: Tensor) -> Tensor:
        return self.velocity(x_t, t, K, V, prefix_mask)


class RaisingExpertModule(ExpertModule):
    def forward(self, x_t: Tensor, t: Tensor, K: Tensor, V: Tensor, prefix_mask: Tensor) -> Tensor:
        raise RuntimeError("injected fault")

    @torch.jit.export
    def velocity_conditioned(self, x_t: Tensor, t: Tensor, modulations: Tensor, K: Tensor, V: Tensor,
                             prefix_mask: Tensor) -> Tensor:
        raise RuntimeError("injected fault")


class BadShapeExpertModule(ExpertModule):
    def forward(self, x_t: Tensor, t: Tensor, K: Tensor, V: Tensor, prefix_mask: Tensor) -> Tensor:
        v = self.velocity(x_t, t, K, V, prefix_mask)
        return v[:, : self.horizon - 1, :]

    @torch.jit.export
    def velocity_conditioned(self, x_t: Tensor, t: Tensor, modulations: Tensor, K: Tensor, V: Tensor,
                             prefix_mask: Tensor) -> Tensor:
        v = self.velocity_modulated(x_t, modulations, K, V, prefix_mask)
        return v[:, : self.horizon - 1, :]


def make_expert_module(policy: Pi05Policy, fault: str = "none") -> ExpertModule:
    if fault == "none":
        return ExpertModule(policy)
    if fault == "raise":
        return RaisingExpertModule(policy)
    if fault == "bad-shape":
        return BadShapeExpertModule(policy)
    raise ValueError(f"fault must be one of {FAULTS}, got {fault!r}")
