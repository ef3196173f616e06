"""Writes tests/data/prompt_parity.json: the server's prompt path, computed by seam_export.prompt.

Usage (from model_export/): /usr/bin/python3 tests/make_prompt_parity.py [--out PATH]

The file holds inputs (prompt, robot-unit state, quantile stats, max_tokens, state_input)
and what the server must make of them: the float32 normalized state, its bins, the prompt
text, the padded token ids and mask, or an error for a prompt that does not fit. Both
tests/test_prompt_parity.py (regenerates it in memory and compares) and the C++ gtest
tests/integration/prompt_parity_test.cc (runs QuantileNormalizer + PromptBuilder on the
inputs) read it. States include values placed within one float32 ulp of bin edges, so any
difference in the order of float operations changes a bin.
"""

import argparse
import json
import os
import sys
from typing import Any, Dict, List

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from seam_export.prompt import PromptEncoder, QuantileNormalizer, clean_prompt, discretize_state, prompt_text  # noqa: E402

FORMAT = "prompt-parity/1"
DEFAULT_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "prompt_parity.json")
SEED = 20240607

# Stats sets: bifurcation-like, a dim with q01 == q99 (range is just the 1e-6), and wide ranges.
STATS = [
    {"name": "bifurcation_like", "q01": [-0.87999088, -0.90225116, 0.0, 0.0], "q99": [0.76856008, 0.75087488, 1.0, 1.0]},
    {"name": "collapsed_dim", "q01": [-1.0, 0.25, -3.5, 0.0], "q99": [1.0, 0.25, 7.25, 1e-3]},
    {"name": "wide", "q01": [-1234.5, 0.001, -0.3, 10.0], "q99": [987.25, 0.002, 0.3, 10.5]},
]

PROMPTS = [
    "reach the goal past the pillar",
    "pick up the object past the first pillar and place it on the goal past the second",
    "  pick_up the\nblock \t\r\n",
    "_x_",
    "",
    "\u00a0caf\u00e9 \u2014 d\u00e9p\u00f4t\u3000",
    "a\n\nb",
]


def _f32(v) -> float:
    return float(np.float32(v))


def _edge_states(norm: QuantileNormalizer, rng: np.random.Generator, count: int) -> List[List[float]]:
    """States whose normalized values sit within an ulp of random bin edges."""
    states = []
    for _ in range(count):
        bins = rng.integers(0, 256, size=norm.dims)
        target = (np.float32(-1.0) + bins.astype(np.float32) / np.float32(128.0)).astype(np.float32)
        x = norm.unnormalize(target)
        step = rng.integers(-2, 3, size=norm.dims)
        for d in range(norm.dims):
            for _ in range(abs(int(step[d]))):
                x[d] = np.nextafter(x[d], np.float32(np.inf if step[d] > 0 else -np.inf), dtype=np.float32)
        states.append([_f32(v) for v in x])
    return states


def _special_states(stats: Dict[str, Any]) -> List[List[float]]:
    q01 = np.asarray(stats["q01"], np.float32)
    q99 = np.asarray(stats["q99"], np.float32)
    mid = (q01 + q99) / np.float32(2)
    span = q99 - q01 + np.float32(1)
    return [[_f32(v) for v in s] for s in (q01, q99, mid, q01 - span, q99 + span, np.zeros_like(q01))]


def _case(prompt: str, stats_index: int, state: List[float], max_tokens: int, state_input: str) -> Dict[str, Any]:
    stats = STATS[stats_index]
    norm = QuantileNormalizer(stats["q01"], stats["q99"])
    normalized = norm.normalize(np.asarray(state, np.float32))
    case: Dict[str, Any] = {
        "prompt": prompt,
        "stats": stats_index,
        "state": state,
        "max_tokens": max_tokens,
        "state_input": state_input,
        "normalized_state": [_f32(v) for v in normalized],
        "bins": discretize_state(normalized),
    }
    if state_input == "discrete_in_prompt":
        case["text"] = prompt_text(clean_prompt(prompt), normalized)
    encoder = PromptEncoder(max_tokens, state_input)
    try:
        tokens, mask, n = encoder.encode(prompt, normalized)
    except ValueError:
        case["error"] = "too_long"
        case["needed_tokens"] = len(encoder.token_ids(prompt, normalized))
        return case
    case["num_tokens"] = n
    case["tokens"] = [int(t) for t in tokens]
    case["mask"] = [int(m) for m in mask]
    return case


def build_document() -> Dict[str, Any]:
    rng = np.random.default_rng(SEED)
    cases: List[Dict[str, Any]] = []
    for si, stats in enumerate(STATS):
        norm = QuantileNormalizer(stats["q01"], stats["q99"])
        states = _special_states(stats) + _edge_states(norm, rng, 8)
        for k, state in enumerate(states):
            prompt = PROMPTS[k % len(PROMPTS)]
            cases.append(_case(prompt, si, state, 128, "discrete_in_prompt"))
    # Random states in and around the range, the bifurcation-sized budget and prompts.
    for k in range(12):
        stats = STATS[0]
        lo, hi = np.asarray(stats["q01"]), np.asarray(stats["q99"])
        state = [_f32(v) for v in rng.uniform(lo - 0.2, hi + 0.2)]
        cases.append(_case(PROMPTS[k % 2], 0, state, 128, "discrete_in_prompt"))
    # Exactly full, one token over, and the state-free prompt format.
    state = [_f32(v) for v in STATS[0]["q99"]]
    needed = len(PromptEncoder(1 << 20).token_ids(PROMPTS[1], QuantileNormalizer(STATS[0]["q01"], STATS[0]["q99"])
                                                  .normalize(np.asarray(state, np.float32))))
    cases.append(_case(PROMPTS[1], 0, state, needed, "discrete_in_prompt"))
    cases.append(_case(PROMPTS[1], 0, state, needed - 1, "discrete_in_prompt"))
    for prompt in PROMPTS[:4]:
        cases.append(_case(prompt, 0, state, 96, "none"))
    # One token per bin (the bifurcation bundle's encoding), at the range ends and beyond.
    for k, special in enumerate(_special_states(STATS[0])):
        cases.append(_case(PROMPTS[k % len(PROMPTS)], 0, special, 128, "state_tokens"))
    return {"format": FORMAT, "generator": "model_export/tests/make_prompt_parity.py", "seed": SEED,
            "stats": STATS, "cases": cases}


def write(path: str = DEFAULT_OUT) -> str:
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        json.dump(build_document(), f, indent=1, ensure_ascii=True)
        f.write("\n")
    return path


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=DEFAULT_OUT)
    print(write(parser.parse_args().out))
