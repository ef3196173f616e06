"""scripts/load_report.py on small hand-written seam-bench load JSON files: a Markdown row per
concurrency level, labels from --label or the file name, and the overlaid PNG written."""
import importlib.util
import json
import os
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "..", "..", "scripts", "load_report.py")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def load_report_module():
    spec = importlib.util.spec_from_file_location("load_report", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def level(concurrency, rps, p50, p99, errors=0):
    requests = 40
    codes = {"OK": requests - errors}
    if errors:
        codes["RESOURCE_EXHAUSTED"] = errors
    return {
        "concurrency": concurrency, "wall_s": 2.0, "requests": requests, "ok": requests - errors,
        "errors": errors, "throughput_rps": rps, "request_rps": rps, "mean_ms": p50 * 1.1,
        "min_ms": p50 * 0.8, "p50_ms": p50, "p90_ms": p50 * 1.5, "p95_ms": p50 * 1.8,
        "p99_ms": p99, "max_ms": p99 * 1.1, "status_codes": codes,
        "methods": {"seam": {"requests": 20, "ok": 20, "guidance_skipped": 0, "mean_ms": p50,
                             "p50_ms": p50, "p90_ms": p50, "p99_ms": p99, "max_ms": p99}},
        "server_mean_ms": {"queue": 0.5 * concurrency, "preprocess": 0.3, "prefix": 10.0,
                           "denoise": 5.0, "guidance": 0.01, "total": p50 - 1.0},
        "client_overhead_ms": 1.0, "warmup_requests": 2 * concurrency, "warmup_errors": 0,
    }


def run(levels):
    return {
        "benchmark": "load", "schema_version": 1, "date": "2025-01-01T00:00:00Z",
        "settings": {"targets": ["127.0.0.1:50051"], "mode": "tail", "concurrency": [1, 4, 16],
                     "duration_s": 10.0, "requests_per_level": None, "warmup_per_robot": 2,
                     "control_hz": 0.0, "execute_steps": 10, "mix": {"seam": 0.5, "baseline": 0.5},
                     "deadline_ms": 30000, "seed": 0, "image_size": 224},
        "model": {"name": "pi05-small", "config": "pi05-small"},
        "machine": {"cpu": "test CPU", "hardware_threads": 2},
        "levels": levels,
    }


@pytest.fixture
def runs(tmp_path):
    batched = tmp_path / "batching_on.json"
    batched.write_text(json.dumps(run([level(1, 10.0, 100.0, 120.0), level(4, 30.0, 130.0, 170.0),
                                       level(16, 38.0, 400.0, 520.0, errors=3)])))
    single = tmp_path / "batching_off.json"
    single.write_text(json.dumps(run([level(1, 10.0, 100.0, 118.0), level(4, 11.0, 360.0, 420.0),
                                      level(16, 11.5, 1400.0, 1600.0)])))
    return str(batched), str(single)


def table_rows(text):
    return [line for line in text.splitlines()
            if line.startswith("| ") and not line.startswith(("| concurrency", "| ---"))]


def test_markdown_table_has_a_row_per_level():
    report = load_report_module()
    text = report.markdown_table(run([level(1, 10.0, 100.0, 120.0), level(4, 30.0, 130.0, 170.0),
                                      level(16, 38.0, 400.0, 520.0, errors=3)]))
    rows = table_rows(text)
    assert len(rows) == 3
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in rows]
    assert [c[0] for c in cells] == ["1", "4", "16"]
    assert cells[1][3] == "30.00" and cells[1][5] == "130.00" and cells[1][8] == "170.00"
    assert cells[2][2] == "3"
    assert cells[2][-1] == "OK 37, RESOURCE_EXHAUSTED 3"


def test_command_line_writes_markdown_and_an_overlaid_png(runs, tmp_path):
    out_md = tmp_path / "load.md"
    out_png = tmp_path / "plots" / "load.png"
    result = subprocess.run([sys.executable, SCRIPT, *runs, "--label", "batching on",
                             "--markdown", str(out_md), "--plot", str(out_png)],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert "**batching on**: pi05-small" in result.stdout
    assert "**batching_off**: pi05-small" in result.stdout  # the file name, without --label
    assert "mix seam 0.5, baseline 0.5" in result.stdout
    assert len(table_rows(result.stdout)) == 6  # two runs, three levels each
    assert out_md.read_text() == result.stdout
    assert out_png.exists()
    assert out_png.read_bytes()[:8] == PNG_MAGIC
    assert out_png.stat().st_size > 10_000  # a drawn figure, not an empty canvas


def test_not_a_load_report_is_a_clear_error(tmp_path):
    other = tmp_path / "denoise.json"
    other.write_text(json.dumps({"benchmark": "denoise", "methods": {}}))
    result = subprocess.run([sys.executable, SCRIPT, str(other)], capture_output=True, text=True,
                            check=False)
    assert result.returncode == 1
    assert "not a seam-bench load report" in result.stderr


def test_too_many_labels_is_a_usage_error(runs):
    result = subprocess.run([sys.executable, SCRIPT, runs[0], "--label", "a", "--label", "b"],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 2
    assert "2 --label for 1 runs" in result.stderr
