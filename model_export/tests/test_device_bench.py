"""seam_export.device_bench on the CPU: the rows it writes and that its loop is SEAM's."""

import json

import torch

from seam_export import device_bench


def test_rows_for_each_batch_and_method(tiny_bundle, tmp_path):
    out = tmp_path / "bench.json"
    assert device_bench.main(["--bundle", tiny_bundle, "--device", "cpu", "--batches", "1,2",
                              "--warmup", "0", "--repeats", "1", "--steps", "2", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["device"] == "cpu"
    rows = result["bundles"][0]["rows"]
    assert [(r["batch"], r["method"]) for r in rows] == [(1, "baseline"), (1, "seam"), (2, "baseline"), (2, "seam")]
    for r in rows:
        assert r["prefix_ms"] > 0 and r["loop_ms"] > 0 and r["loop_graph_ms"] is None
        assert abs(r["chunk_ms"] - (r["prefix_ms"] + r["loop_ms"])) < 1e-9


def test_loop_correction_is_vls_on_the_window():
    # A zero velocity field isolates the correction: after one step (s = 1) each guided entry
    # becomes x + 2(target − weight·x) = x(1 − 2λ) + 2λ·a, the rest stays x.
    m = {"horizon": 30, "action_dim": 4, "real_action_dim": 3}
    terms = device_bench._vls_terms(m, 1, torch.device("cpu"))
    x0 = torch.ones(1, 30, 4)
    zero = lambda x, t, K, V, mask: torch.zeros_like(x)  # noqa: E731
    x = device_bench._loop(zero, x0, None, None, None, [torch.ones(1)], terms)
    assert torch.allclose(x[0, :20, :3], torch.full((20, 3), 1 - 0.2 + 0.2 * 0.3))
    assert torch.equal(x[0, 20:], x0[0, 20:]) and torch.equal(x[0, :, 3], x0[0, :, 3])
