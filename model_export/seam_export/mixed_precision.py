"""Mixed precision for the exported modules: bf16 weights with fp32 norms, as openpi keeps them.

Contract
- ``Linear`` is ``nn.Linear`` (same parameters, same state_dict keys) whose forward first
  casts its input to the weight's dtype. Every projection in the policy uses it, so a module
  whose weights were cast by ``cast_for_compute`` runs without any other change: each matmul
  runs in its layer's dtype, and a bf16 output meeting an fp32 tensor promotes to fp32.
  With fp32 weights the cast is a no-op (no copy), so fp32 numerics are bit-identical to
  plain ``nn.Linear``.
- ``keeps_fp32(name)``: True for the parameters openpi keeps in float32 — every norm
  parameter (RMSNorm weights, LayerNorms, the adaRMS ``dense`` layers: names containing
  ``norm``), the patch and position embeddings, and the top-level projections
  (``action_in_proj``, ``action_out_proj``, ``time_mlp_in``, ``time_mlp_out``).
- ``cast_for_compute(module, dtype)`` casts every other floating-point parameter to
  ``dtype`` in place and returns the module. Norm arithmetic, softmax and attention run in
  float32 regardless (gemma.RMSNorm, attention.py), so only the large matmuls change.
- ``WEIGHT_DTYPES`` maps the manifest's ``dtype`` strings onto torch dtypes.
"""

from typing import Dict

import torch
import torch.nn.functional as F
from torch import Tensor, nn

WEIGHT_DTYPES: Dict[str, torch.dtype] = {"float32": torch.float32, "bfloat16": torch.bfloat16}

_FP32_TOP_LEVEL = ("action_in_proj.", "action_out_proj.", "time_mlp_in.", "time_mlp_out.")
_FP32_FRAGMENTS = ("norm", "patch_embedding", "position_embedding")


class Linear(nn.Linear):
    def forward(self, x: Tensor) -> Tensor:
        return F.linear(x.to(self.weight.dtype), self.weight, self.bias)


def keeps_fp32(name: str) -> bool:
    if name.startswith(_FP32_TOP_LEVEL):
        return True
    return any(fragment in name for fragment in _FP32_FRAGMENTS)


@torch.no_grad()
def cast_for_compute(module: nn.Module, dtype: torch.dtype) -> nn.Module:
    for name, param in module.named_parameters():
        if param.is_floating_point() and not keeps_fp32(name):
            param.data = param.data.to(dtype)
    return module
