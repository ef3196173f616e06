"""The server's observation -> prompt tokens path, in Python, bit for bit.

Contract (mirrors server/preprocess/{quantile_normalizer,prompt_builder,tokenizer}.h; the
prompt parity test checks it against the C++ code)
- ``QuantileNormalizer(q01, q99, lerobot_eps=None)``: per dim, in float32 with exactly the
  C++ order of operations: ``range = q99 − q01 + 1e-6`` (openpi's), or with ``lerobot_eps``
  LeRobot's QUANTILES denominator ``range = q99 − q01``, ``lerobot_eps`` where that is 0;
  ``normalize(x) = (x − q01) / range · 2 − 1``, ``unnormalize(y) = (y + 1) / 2 · range + q01``.
  Only the first ``dims`` entries of the last axis are transformed; further entries (padded
  action dims) pass through. Inputs must be finite (ValueError otherwise). Stats must have
  equal length, be finite and q99 ≥ q01. ``QuantileNormalizer.from_manifest(normalization,
  key)`` builds the one a manifest's ``normalization`` names for "state" or "actions"
  (modes ``quantile`` and ``lerobot_quantiles``).
- ``clean_prompt(text)``: Python ``str.strip()``, then every "_" and "\\n" becomes " ".
- ``discretize_state(values)``: ``digitize(s, linspace(−1, 1, 257)[:−1]) − 1`` clipped to
  [0, 255] (floor((s + 1)·128) inside [−1, 1)), on float32 values compared in float64: the
  state tokens' bins. ``prompt_state_bins(values)``: the same unclipped, as openpi writes the
  prompt's text (−1 below −1).
- ``prompt_text(cleaned, normalized_state)``: ``"Task: {cleaned}, State: {b0} ... {bn-1};\\nAction: "``.
- ``byte_encode(text, add_bos)``: id = 3 + UTF-8 byte, BOS = 1 first when add_bos; pad id 0.
- ``PromptEncoder(max_tokens, state_input)``: ``encode(prompt, normalized_state)`` returns
  (tokens [max_tokens] int64, mask [max_tokens] bool, num_tokens); a prompt needing more
  than max_tokens raises ValueError (never truncated, as in C++). ``state_input`` "none"
  gives BOS + cleaned bytes + "\\n" and ignores the state; "state_tokens" gives the
  ``prompt_text`` bytes with the bins left out, and one id ``FIRST_STATE_TOKEN_ID + b`` (259 + b)
  per state value in their place.
- ``state_bin_centres(bins)``: −1 + (b + ½)/128 in float32, what a bin says about the value.
- Pure numpy (no torch), so the parity data can be generated without loading a model.
"""

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

PAD_ID = 0
BOS_ID = 1
EOS_ID = 2
FIRST_BYTE_ID = 3
BYTE_VOCAB_SIZE = FIRST_BYTE_ID + 256
NUM_STATE_BINS = 256
FIRST_STATE_TOKEN_ID = BYTE_VOCAB_SIZE  # "state_tokens": bin b of any state value is id 259 + b
STATE_TOKEN_VOCAB_SIZE = FIRST_STATE_TOKEN_ID + NUM_STATE_BINS
EPSILON = np.float32(1e-6)
STATE_INPUTS = ("discrete_in_prompt", "state_tokens", "none")
LEROBOT_EPS = 1e-8  # LeRobot's normalizer steps' eps, the manifest's default for lerobot_quantiles


class QuantileNormalizer:
    """π0.5 quantile normalization on float32 arrays (the last axis is the dim axis)."""

    def __init__(self, q01: Sequence[float], q99: Sequence[float], lerobot_eps: Optional[float] = None):
        self.q01 = np.asarray(q01, dtype=np.float32).reshape(-1)
        self.q99 = np.asarray(q99, dtype=np.float32).reshape(-1)
        if self.q01.shape != self.q99.shape:
            raise ValueError(f"q01 has {self.q01.size} dims but q99 has {self.q99.size}")
        if not (np.all(np.isfinite(self.q01)) and np.all(np.isfinite(self.q99))):
            raise ValueError("quantiles must be finite")
        if np.any(self.q99 < self.q01):
            raise ValueError("q99 must be >= q01 in every dim")
        spread = self.q99 - self.q01
        if lerobot_eps is None:
            self.range = spread + EPSILON
        else:
            eps = np.float32(lerobot_eps)
            if not (np.isfinite(eps) and eps > 0):
                raise ValueError(f"lerobot_eps must be finite and > 0, got {lerobot_eps!r}")
            self.range = np.where(spread == 0, eps, spread).astype(np.float32)

    @classmethod
    def from_manifest(cls, normalization: Dict[str, Any], key: str) -> "QuantileNormalizer":
        """The normalizer of a manifest's ``normalization`` for ``key`` ("state" or "actions")."""
        mode = normalization.get("mode")
        stats = normalization[key]
        if mode == "quantile":
            return cls(stats["q01"], stats["q99"])
        if mode == "lerobot_quantiles":
            return cls(stats["q01"], stats["q99"], stats.get("eps", LEROBOT_EPS))
        raise ValueError(f"normalization.mode {mode!r} has no quantile normalizer here")

    @property
    def dims(self) -> int:
        return int(self.q01.size)

    def _apply(self, values, forward: bool) -> np.ndarray:
        x = np.array(values, dtype=np.float32)  # a copy: the caller's array is never changed
        if not np.all(np.isfinite(x)):
            raise ValueError("values must be finite")
        m = min(self.dims, x.shape[-1])
        head = x[..., :m]
        q01, rng = self.q01[:m], self.range[:m]
        if forward:
            x[..., :m] = (head - q01) / rng * np.float32(2.0) - np.float32(1.0)
        else:
            x[..., :m] = (head + np.float32(1.0)) / np.float32(2.0) * rng + q01
        return x

    def normalize(self, values) -> np.ndarray:
        return self._apply(values, forward=True)

    def unnormalize(self, values) -> np.ndarray:
        return self._apply(values, forward=False)


def clean_prompt(text: str) -> str:
    return text.strip().replace("_", " ").replace("\n", " ")


# linspace(-1, 1, 257)[:-1]: every edge is -1 + i/128, exact in binary (as in the C++ table).
_STATE_BIN_EDGES = np.array([-1.0 + i / 128.0 for i in range(NUM_STATE_BINS)], dtype=np.float64)


def discretize_state(normalized_state) -> List[int]:
    values = np.asarray(normalized_state, dtype=np.float32).astype(np.float64).reshape(-1)
    if not np.all(np.isfinite(values)):
        raise ValueError("normalized state must be finite")
    bins = np.digitize(values, _STATE_BIN_EDGES) - 1
    return [int(b) for b in np.clip(bins, 0, NUM_STATE_BINS - 1)]


def prompt_state_bins(normalized_state) -> List[int]:
    """The bins openpi writes into the prompt's text: ``digitize(s, edges) − 1`` unclipped, so a
    value below −1 (a state under the checkpoint's q01) is written as −1, as upstream does; at
    the top digitize already stops at 255."""
    values = np.asarray(normalized_state, dtype=np.float32).astype(np.float64).reshape(-1)
    if not np.all(np.isfinite(values)):
        raise ValueError("normalized state must be finite")
    return [int(b) for b in np.digitize(values, _STATE_BIN_EDGES) - 1]


def state_bin_centres(bins) -> np.ndarray:
    """The centre of each bin in normalized units: −1 + (b + ½)/128, float32."""
    return (np.float32(-1.0) + (np.asarray(bins, dtype=np.float32) + np.float32(0.5)) / np.float32(128.0))


# The text around the state in π0.5's prompt, for both ways of writing the bins.
def _state_prompt_head(cleaned: str) -> str:
    return f"Task: {cleaned}, State: "


STATE_PROMPT_TAIL = ";\nAction: "


def prompt_text(cleaned: str, normalized_state) -> str:
    bins = " ".join(str(b) for b in prompt_state_bins(normalized_state))
    return _state_prompt_head(cleaned) + bins + STATE_PROMPT_TAIL


def byte_encode(text: str, add_bos: bool) -> List[int]:
    ids = [BOS_ID] if add_bos else []
    ids.extend(FIRST_BYTE_ID + b for b in text.encode("utf-8"))
    return ids


class PromptEncoder:
    """Prompt + normalized state -> padded byte-tokenizer ids and mask, as the server builds them."""

    def __init__(self, max_tokens: int, state_input: str = "discrete_in_prompt"):
        if max_tokens < 1:
            raise ValueError(f"max_tokens must be >= 1, got {max_tokens}")
        if state_input not in STATE_INPUTS:
            raise ValueError(f"state_input must be one of {STATE_INPUTS}, got {state_input!r}")
        self.max_tokens = int(max_tokens)
        self.state_input = state_input

    def token_ids(self, prompt: str, normalized_state) -> List[int]:
        """The unpadded sequence, any length."""
        cleaned = clean_prompt(prompt)
        if self.state_input == "discrete_in_prompt":
            return byte_encode(prompt_text(cleaned, normalized_state), add_bos=True)
        if self.state_input == "state_tokens":
            bins = discretize_state(normalized_state)
            return (byte_encode(_state_prompt_head(cleaned), add_bos=True)
                    + [FIRST_STATE_TOKEN_ID + b for b in bins]
                    + byte_encode(STATE_PROMPT_TAIL, add_bos=False))
        return byte_encode(cleaned, add_bos=True) + byte_encode("\n", add_bos=False)

    def encode(self, prompt: str, normalized_state) -> Tuple[np.ndarray, np.ndarray, int]:
        ids = self.token_ids(prompt, normalized_state)
        if len(ids) > self.max_tokens:
            raise ValueError(
                f"prompt needs {len(ids)} tokens but the model takes at most {self.max_tokens} (max_tokens)"
            )
        tokens = np.full(self.max_tokens, PAD_ID, dtype=np.int64)
        tokens[: len(ids)] = ids
        mask = np.zeros(self.max_tokens, dtype=bool)
        mask[: len(ids)] = True
        return tokens, mask, len(ids)


def longest_prompt_tokens(prompts: Sequence[str], state_dim: int,
                          state_input: str = "discrete_in_prompt") -> int:
    """Tokens of the longest task prompt with the widest possible state (every bin >= 100)."""
    widest_state = np.full(state_dim, 0.999, dtype=np.float32)  # bin 255 for every value
    encoder = PromptEncoder(max_tokens=1 << 30, state_input=state_input)
    return max(len(encoder.token_ids(p, widest_state)) for p in prompts)
