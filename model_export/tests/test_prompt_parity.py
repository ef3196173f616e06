"""The committed prompt parity cases (read by the C++ prompt_parity_test) match prompt.py today."""

import json
import os

import make_prompt_parity

from seam_export.prompt import PromptEncoder, QuantileNormalizer


def _committed():
    with open(make_prompt_parity.DEFAULT_OUT, encoding="utf-8") as f:
        return json.load(f)


def test_committed_file_equals_regenerated():
    # Through a JSON round trip, as the file stores it (floats as shortest reprs).
    regenerated = json.loads(json.dumps(make_prompt_parity.build_document()))
    assert _committed() == regenerated, (
        "prompt_parity.json is stale: run /usr/bin/python3 tests/make_prompt_parity.py")


def test_cases_cover_both_outcomes_and_bin_edges():
    doc = _committed()
    cases = doc["cases"]
    assert sum("error" in c for c in cases) >= 1
    assert sum("tokens" in c for c in cases) >= 50
    assert {c["state_input"] for c in cases} == {"discrete_in_prompt", "state_tokens", "none"}
    # Edge cases: some normalized value within 1e-6 of a bin edge -1 + i/128.
    near_edge = 0
    for c in cases:
        for v in c["normalized_state"]:
            if -1.0 <= v < 1.0 and abs((v + 1.0) * 128.0 - round((v + 1.0) * 128.0)) < 1e-4:
                near_edge += 1
    assert near_edge >= 20


def test_cases_are_consistent_with_the_encoder():
    doc = _committed()
    for c in doc["cases"]:
        stats = doc["stats"][c["stats"]]
        norm = QuantileNormalizer(stats["q01"], stats["q99"])
        y = norm.normalize(c["state"])
        assert [float(v) for v in y] == c["normalized_state"]
        if "tokens" in c:
            tokens, mask, n = PromptEncoder(c["max_tokens"], c["state_input"]).encode(c["prompt"], y)
            assert list(tokens) == c["tokens"] and [int(m) for m in mask] == c["mask"] and n == c["num_tokens"]


def test_generator_writes_the_file(tmp_path):
    out = make_prompt_parity.write(os.path.join(str(tmp_path), "p.json"))
    with open(out, encoding="utf-8") as f:
        assert json.load(f) == _committed()
