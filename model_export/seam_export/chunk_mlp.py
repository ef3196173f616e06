"""The chunk-MLP policy: the bundle contract of π0.5 around a plain flow-matching MLP.

Why it exists: on the 2-core CPU, π0.5's layer structure at toy size (config ``bifurcation``)
did not reach a competent policy within the 2-hour training budget, while a plain MLP on the
same demos did (docs/benchmark.md). This keeps everything the server relies on, the two
programs and their tensors, and drops the transformer.

Contract (config ``architecture == "chunk_mlp"``; BUNDLE_FORMAT.md's programs unchanged)
- ``ConditionPrefix`` is prefix.pt: ``forward(images [B, C, 3, S, S], image_mask [B, C], tokens
  [B, T] i64, token_mask [B, T]) -> (K, V [1, B, P, head_dim] f32, prefix_mask [B, P])`` with
  P = C·tokens_per_image + T. It reads the prompt only (the camera slots are kept for the
  contract and never read): the task from the prompt's text tokens (valid ids below the state
  tokens'), by ``cfg.chunk_mlp_task_encoding``: "mean_tokens", the mean of learned per-token
  embeddings; "label_hash", the learned row h mod LABEL_HASH_ROWS of a table, where
  h = Σ (id + 1)·w[j] over the text tokens, j the token's index among the text tokens and w a
  fixed table of odd int64 weights below 2^20 (seeded, saved in the program), so that every
  distinct text, the task label in it, gets a row of its own as a one-hot would. The state as
  the bin centres
  −1 + (b + ½)/128 of the first ``state_dim`` state tokens (ids 259 + b) in prompt order.
  The condition c = [state (S), task (task_dim)] is written to K[0, :, 0, :S + task_dim]; every
  other entry of K and V is 0, and V = K. prefix_mask is the image mask expanded per image
  token, then token_mask (as π0.5's). A prompt with fewer state tokens reads 0 for the
  missing values.
- ``ChunkMLPExpert`` is expert.pt: ``forward(x_t [B, H, D], t [B], K, V, prefix_mask) -> v
  [B, H, D]``: c from K[0, :, 0, :S + task_dim]; input [x_t's real dims flattened (H·r), c,
  sinusoidal(t) (pi05.SinusoidalTimeEmbedding, width ``time_dim``)]; ``depth`` Linear + SiLU
  layers of ``width``; a Linear to H·r; padded dims of v are 0. The Linears are
  mixed_precision.Linear (same parameters and numerics in float32), so seam-server can run
  the expert with bfloat16 weights (--compute-dtype). Rows are independent,
  differentiable in x_t (RTC), K and V are only read.
- Both carry the int attributes the runtime checks (num_layers = 1, head_dim, prefix_len,
  image_size, num_cameras, max_tokens, tokens_per_image; horizon, action_dim) and raise a
  RuntimeError naming the tensor on a wrong rank or size. TorchScript-compatible.
- ``ChunkMLPPolicy(cfg)`` holds both (``prefix_module``, ``expert_module``) and is what the
  trainer optimises; ``init_chunk_mlp(policy, seed)`` initialises it deterministically
  (torch.manual_seed(seed), PyTorch's default Linear init, the task embedding N(0, 1): its
  mean over the prompt is then of the state's scale, not 50 times smaller; the label rows are
  drawn N(0, 1/task_dim), one unit long, as the state's scale).
"""

from typing import List, Tuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import LABEL_HASH_ROWS, ModelConfig
from .contract import check_expert_inputs, check_prefix_inputs, prefix_mask
from .mixed_precision import Linear
from .pi05 import SinusoidalTimeEmbedding
from .prompt import FIRST_STATE_TOKEN_ID, NUM_STATE_BINS

TIME_DIM = 64
LABEL_HASH_SEED = 20261222  # the hash weights' generator seed: part of the program, never retrained


class ConditionPrefix(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.label_hash = cfg.chunk_mlp_task_encoding == "label_hash"
        rows = LABEL_HASH_ROWS if self.label_hash else FIRST_STATE_TOKEN_ID
        self.task_embedding = nn.Embedding(rows, cfg.chunk_mlp_task_dim)
        self.hash_rows = rows
        g = torch.Generator().manual_seed(LABEL_HASH_SEED)
        # A buffer, not a parameter: the optimiser never moves it; non-persistent, so the
        # state dicts of "mean_tokens" checkpoints keep their keys (the scripted program
        # still carries it).
        self.register_buffer("hash_weights", torch.randint(0, 1 << 19, (cfg.max_tokens,), generator=g) * 2 + 1,
                             persistent=False)
        self.state_dim = cfg.state_dim
        self.cond_dim = cfg.state_dim + cfg.chunk_mlp_task_dim
        # Attributes, because TorchScript cannot read module-level ints.
        self.first_state_token = FIRST_STATE_TOKEN_ID
        self.num_state_bins = NUM_STATE_BINS
        self.num_layers = 1
        self.head_dim = cfg.head_dim
        self.prefix_len = cfg.prefix_len
        self.image_size = cfg.vision.image_size
        self.num_cameras = cfg.num_cameras
        self.max_tokens = cfg.max_tokens
        self.tokens_per_image = cfg.tokens_per_image

    def condition(self, tokens: Tensor, token_mask: Tensor) -> Tensor:
        """c [B, state_dim + task_dim] from the prompt tokens."""
        valid = token_mask.to(torch.bool)
        is_text = valid & (tokens < self.first_state_token)
        is_state = valid & (tokens >= self.first_state_token)
        text_ids = torch.where(is_text, tokens, torch.zeros_like(tokens))
        if self.label_hash:
            j = (torch.cumsum(is_text.to(torch.int64), dim=1) - 1).clamp(min=0)
            terms = (text_ids.to(torch.int64) + 1) * self.hash_weights[j]
            h = torch.where(is_text, terms, torch.zeros_like(terms)).sum(dim=1) % self.hash_rows
            task = self.task_embedding(h)
        else:
            weights = is_text.to(torch.float32)
            task = (self.task_embedding(text_ids) * weights[:, :, None]).sum(dim=1)
            task = task / weights.sum(dim=1, keepdim=True).clamp(min=1.0)
        bins = (tokens - self.first_state_token).clamp(0, self.num_state_bins - 1).to(torch.float32)
        centres = -1.0 + (bins + 0.5) / 128.0
        order = torch.cumsum(is_state.to(torch.int64), dim=1) - 1  # k-th state token: order k
        values: List[Tensor] = []
        for k in range(self.state_dim):
            pick = (is_state & (order == k)).to(torch.float32)
            values.append((centres * pick).sum(dim=1))
        state = torch.stack(values, dim=1)
        return torch.cat([state, task.to(torch.float32)], dim=1)

    def forward(self, images: Tensor, image_mask: Tensor, tokens: Tensor,
                token_mask: Tensor) -> Tuple[Tensor, Tensor, Tensor]:
        check_prefix_inputs(images, image_mask, tokens, token_mask, self.num_cameras, self.image_size, self.max_tokens)
        b = images.shape[0]
        cond = self.condition(tokens, token_mask)
        K = torch.zeros(1, b, self.prefix_len, self.head_dim, dtype=torch.float32, device=tokens.device)
        K[0, :, 0, : self.cond_dim] = cond
        return K, K, prefix_mask(image_mask, token_mask, self.tokens_per_image)


class ChunkMLPExpert(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.real_dims = cfg.real_action_dim
        self.cond_dim = cfg.state_dim + cfg.chunk_mlp_task_dim
        self.time_embedding = SinusoidalTimeEmbedding(TIME_DIM)
        layers: List[nn.Module] = []
        n_in = cfg.horizon * cfg.real_action_dim + self.cond_dim + TIME_DIM
        for _ in range(cfg.expert.depth):
            layers += [Linear(n_in, cfg.expert.width), nn.SiLU()]
            n_in = cfg.expert.width
        layers.append(Linear(n_in, cfg.horizon * cfg.real_action_dim))
        self.net = nn.Sequential(*layers)
        self.num_layers = 1
        self.head_dim = cfg.head_dim
        self.prefix_len = cfg.prefix_len
        self.horizon = cfg.horizon
        self.action_dim = cfg.action_dim

    def forward(self, x_t: Tensor, t: Tensor, K: Tensor, V: Tensor, prefix_mask: Tensor) -> Tensor:
        check_expert_inputs(x_t, t, K, V, prefix_mask, self.horizon, self.action_dim, self.num_layers, self.head_dim)
        b = x_t.shape[0]
        cond = K[0, :, 0, : self.cond_dim]
        inp = torch.cat([x_t[:, :, : self.real_dims].reshape(b, -1), cond, self.time_embedding(t)], dim=1)
        v = self.net(inp).to(torch.float32).reshape(b, self.horizon, self.real_dims)
        return F.pad(v, (0, self.action_dim - self.real_dims))


class ChunkMLPPolicy(nn.Module):
    """Parameter container of the two programs (what the trainer optimises and exports)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.prefix_module = ConditionPrefix(cfg)
        self.expert_module = ChunkMLPExpert(cfg)

    def counts(self) -> Tuple[int, int]:
        """(prefix, expert) parameter counts."""
        return (sum(p.numel() for p in self.prefix_module.parameters()),
                sum(p.numel() for p in self.expert_module.parameters()))


@torch.no_grad()
def init_chunk_mlp(policy: ChunkMLPPolicy, seed: int) -> ChunkMLPPolicy:
    torch.manual_seed(seed)
    for m in policy.expert_module.net:
        if isinstance(m, nn.Linear):
            m.reset_parameters()
    prefix = policy.prefix_module
    prefix.task_embedding.weight.normal_(0.0, 1.0 if not prefix.label_hash else prefix.task_embedding.weight.shape[1] ** -0.5)
    return policy
