"""Gemma blocks: the prefix language model and the adaRMS-conditioned action expert.

Contract (TorchScript-compatible; parameter names follow openpi's PyTorch layout; every
projection is mixed_precision.Linear, so weights cast to bf16 by cast_for_compute just work)
- ``RMSNorm``: ``x · rsqrt(mean(x²) + eps) · (1 + weight)``, computed in float32; ``weight``
  is initialised to 0.
- ``AdaRMSNorm``: no ``weight``, only ``dense`` = Linear(width → 3·width, bias). With
  ``scale, shift, gate = dense(cond)`` (chunks of width, in that order) it returns
  ``(rms(x)·(1 + scale) + shift, gate)``; callers form the gated residual ``x + y·gate``
  (the final norm ignores its gate).
- ``GemmaMLP``: ``down(gelu_tanh(gate(x)) · up(x))``; Gemma linears have no bias.
- Attention: ``self_attn.{q_proj, k_proj, v_proj, o_proj}``, one KV head, scale
  1/sqrt(head_dim), split-half RoPE on q and k (K is cached after RoPE).
- ``GemmaLanguageModel.kv_cache(embeds [B, P, W], mask [B, P] bool)`` returns K, V of shape
  [depth, B, P, head_dim], always float32 (also under bf16 weights): positions = cumsum(mask) − 1, bidirectional attention over valid
  tokens. The last layer only computes its K/V (its attention output and MLP are skipped,
  since nothing downstream reads them).
- ``GemmaExpertModel.forward(x [B, H, W], cond [B, W], positions [B, H], K, V, prefix_mask)``
  returns the final-normed hidden states [B, H, W]. Suffix tokens attend to valid prefix
  tokens (layer l reads K[l], V[l]) and to all suffix tokens. K and V are read, never written.
  It is ``forward_modulated(x, conditioning(cond), ...)``: ``conditioning`` stacks every
  adaRMS modulation [2·depth + 1, B, 3W], which depends on the time only.
"""

from typing import List, Tuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .attention import Rotary, apply_rope, mqa_attention, mqa_attention_cached
from .config import GemmaConfig
from .mixed_precision import Linear


class RMSNorm(nn.Module):
    def __init__(self, width: int, eps: float = 1e-6):
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(torch.zeros(width))

    def forward(self, x: Tensor) -> Tensor:
        xf = x.to(torch.float32)
        normed = xf * torch.rsqrt(xf.pow(2).mean(dim=-1, keepdim=True) + self.eps)
        return (normed * (1.0 + self.weight.to(torch.float32))).to(x.dtype)


class AdaRMSNorm(nn.Module):
    def __init__(self, width: int, eps: float = 1e-6):
        super().__init__()
        self.eps = eps
        self.width = width
        self.dense = Linear(width, 3 * width)

    def modulation(self, cond: Tensor) -> Tensor:
        """dense(cond) [B, 3W]: depends on the time condition only, so it can be computed once
        per denoising time and reused (ExpertModule.conditioning)."""
        return self.dense(cond)

    def modulate(self, x: Tensor, modulation: Tensor) -> Tuple[Tensor, Tensor]:
        xf = x.to(torch.float32)
        normed = xf * torch.rsqrt(xf.pow(2).mean(dim=-1, keepdim=True) + self.eps)
        m = modulation[:, None, :]  # [B, 1, 3W]
        scale = m[:, :, : self.width]
        shift = m[:, :, self.width : 2 * self.width]
        gate = m[:, :, 2 * self.width :]
        y = normed * (1.0 + scale.to(torch.float32)) + shift.to(torch.float32)
        return y.to(x.dtype), gate

    def forward(self, x: Tensor, cond: Tensor) -> Tuple[Tensor, Tensor]:
        return self.modulate(x, self.modulation(cond))


class GemmaMLP(nn.Module):
    def __init__(self, width: int, mlp_dim: int):
        super().__init__()
        self.gate_proj = Linear(width, mlp_dim, bias=False)
        self.up_proj = Linear(width, mlp_dim, bias=False)
        self.down_proj = Linear(mlp_dim, width, bias=False)

    def forward(self, x: Tensor) -> Tensor:
        return self.down_proj(F.gelu(self.gate_proj(x), approximate="tanh") * self.up_proj(x))


class GemmaAttention(nn.Module):
    """Projections only; the attention itself depends on where the keys come from."""

    def __init__(self, cfg: GemmaConfig):
        super().__init__()
        self.num_heads = cfg.num_heads
        self.head_dim = cfg.head_dim
        self.scale = float(cfg.head_dim) ** -0.5
        self.q_proj = Linear(cfg.width, cfg.num_heads * cfg.head_dim, bias=False)
        self.k_proj = Linear(cfg.width, cfg.num_kv_heads * cfg.head_dim, bias=False)
        self.v_proj = Linear(cfg.width, cfg.num_kv_heads * cfg.head_dim, bias=False)
        self.o_proj = Linear(cfg.num_heads * cfg.head_dim, cfg.width, bias=False)

    def project_kv(self, h: Tensor, cos: Tensor, sin: Tensor) -> Tuple[Tensor, Tensor]:
        """k (after RoPE), v: [B, S, head_dim] for the single KV head."""
        k = apply_rope(self.k_proj(h), cos, sin)
        return k, self.v_proj(h)

    def project_q(self, h: Tensor, cos: Tensor, sin: Tensor) -> Tensor:
        """q after RoPE: [B, S, num_heads, head_dim]."""
        b, s = h.shape[0], h.shape[1]
        q = self.q_proj(h).view(b, s, self.num_heads, self.head_dim)
        return apply_rope(q, cos[:, :, None, :], sin[:, :, None, :])


class GemmaDecoderLayer(nn.Module):
    def __init__(self, cfg: GemmaConfig):
        super().__init__()
        self.input_layernorm = RMSNorm(cfg.width, cfg.rms_eps)
        self.self_attn = GemmaAttention(cfg)
        self.post_attention_layernorm = RMSNorm(cfg.width, cfg.rms_eps)
        self.mlp = GemmaMLP(cfg.width, cfg.mlp_dim)

    def kv_only(self, x: Tensor, cos: Tensor, sin: Tensor) -> Tuple[Tensor, Tensor]:
        return self.self_attn.project_kv(self.input_layernorm(x), cos, sin)

    def forward(self, x: Tensor, cos: Tensor, sin: Tensor, mask: Tensor) -> Tuple[Tensor, Tensor, Tensor]:
        h = self.input_layernorm(x)
        k, v = self.self_attn.project_kv(h, cos, sin)
        q = self.self_attn.project_q(h, cos, sin)
        attn = mqa_attention(q, k, v, mask, self.self_attn.scale)
        x = x + self.self_attn.o_proj(attn)
        x = x + self.mlp(self.post_attention_layernorm(x))
        return x, k, v


class GemmaLanguageModel(nn.Module):
    """The PaliGemma language model (``...paligemma.model.language_model``)."""

    def __init__(self, cfg: GemmaConfig):
        super().__init__()
        self.width = cfg.width
        self.embed_tokens = nn.Embedding(cfg.vocab_size, cfg.width)
        self.layers = nn.ModuleList([GemmaDecoderLayer(cfg) for _ in range(cfg.depth)])
        self.norm = RMSNorm(cfg.width, cfg.rms_eps)
        self.rotary_emb = Rotary(cfg.head_dim, cfg.rope_theta)
        self.num_layers = cfg.depth

    def embed(self, tokens: Tensor) -> Tensor:
        """Token embeddings scaled by sqrt(width)."""
        return self.embed_tokens(tokens) * (float(self.width) ** 0.5)

    def kv_cache(self, embeds: Tensor, mask: Tensor) -> Tuple[Tensor, Tensor]:
        positions = torch.cumsum(mask.to(torch.int64), dim=1) - 1
        cos, sin = self.rotary_emb.cos_sin(positions)
        keys: List[Tensor] = []
        values: List[Tensor] = []
        x = embeds
        for i, layer in enumerate(self.layers):
            if i < self.num_layers - 1:
                x, k, v = layer(x, cos, sin, mask)
            else:
                k, v = layer.kv_only(x, cos, sin)
            keys.append(k)
            values.append(v)
        # The cache crosses the module boundary in float32 whatever the weights' dtype.
        return torch.stack(keys, dim=0).to(torch.float32), torch.stack(values, dim=0).to(torch.float32)


class ExpertDecoderLayer(nn.Module):
    def __init__(self, cfg: GemmaConfig):
        super().__init__()
        self.input_layernorm = AdaRMSNorm(cfg.width, cfg.rms_eps)
        self.self_attn = GemmaAttention(cfg)
        self.post_attention_layernorm = AdaRMSNorm(cfg.width, cfg.rms_eps)
        self.mlp = GemmaMLP(cfg.width, cfg.mlp_dim)

    def forward_modulated(
        self,
        x: Tensor,
        input_modulation: Tensor,
        post_modulation: Tensor,
        cos: Tensor,
        sin: Tensor,
        k_cache: Tensor,
        v_cache: Tensor,
        cache_mask: Tensor,
    ) -> Tensor:
        h, gate = self.input_layernorm.modulate(x, input_modulation)
        k, v = self.self_attn.project_kv(h, cos, sin)
        q = self.self_attn.project_q(h, cos, sin)
        # The attention's matmuls run in the layer's weight dtype, as openpi's bf16 model
        # runs them: the float32 cache (the module contract) and RoPE's float32 query are
        # cast for it. With float32 weights every cast is a no-op.
        w = self.self_attn.o_proj.weight.dtype
        attn = mqa_attention_cached(q.to(w), k_cache.to(w), v_cache.to(w), cache_mask, k.to(w), v.to(w),
                                    self.self_attn.scale)
        x = x + self.self_attn.o_proj(attn) * gate
        h, gate = self.post_attention_layernorm.modulate(x, post_modulation)
        return x + self.mlp(h) * gate


class GemmaExpertModel(nn.Module):
    """The action expert stack (``...gemma_expert.model``); it has no token embedding."""

    def __init__(self, cfg: GemmaConfig):
        super().__init__()
        self.layers = nn.ModuleList([ExpertDecoderLayer(cfg) for _ in range(cfg.depth)])
        self.norm = AdaRMSNorm(cfg.width, cfg.rms_eps)
        self.rotary_emb = Rotary(cfg.head_dim, cfg.rope_theta)

    def conditioning(self, cond: Tensor) -> Tensor:
        """Every adaRMS modulation of the stack, [2·depth + 1, B, 3W] (layer l's input norm at
        2l, its post-attention norm at 2l + 1, the final norm last). They depend on the time
        condition only: for pi05 they are 37 matrix-vector products over 3·1024² float32
        weights, ~0.47 GB read per call, which is why the server computes them once per time."""
        mods: List[Tensor] = []
        for layer in self.layers:
            mods.append(layer.input_layernorm.modulation(cond))
            mods.append(layer.post_attention_layernorm.modulation(cond))
        mods.append(self.norm.modulation(cond))
        return torch.stack(mods, dim=0)

    def forward_modulated(
        self,
        x: Tensor,
        modulations: Tensor,
        positions: Tensor,
        K: Tensor,
        V: Tensor,
        prefix_mask: Tensor,
    ) -> Tensor:
        cos, sin = self.rotary_emb.cos_sin(positions)
        for i, layer in enumerate(self.layers):
            x = layer.forward_modulated(x, modulations[2 * i], modulations[2 * i + 1], cos, sin, K[i], V[i],
                                        prefix_mask)
        y, _gate = self.norm.modulate(x, modulations[2 * len(self.layers)])
        return y

    def forward(
        self,
        x: Tensor,
        cond: Tensor,
        positions: Tensor,
        K: Tensor,
        V: Tensor,
        prefix_mask: Tensor,
    ) -> Tensor:
        return self.forward_modulated(x, self.conditioning(cond), positions, K, V, prefix_mask)


class GemmaExpert(nn.Module):
    """Wrapper giving the ``gemma_expert.model.*`` key prefix."""

    def __init__(self, cfg: GemmaConfig):
        super().__init__()
        self.model = GemmaExpertModel(cfg)
