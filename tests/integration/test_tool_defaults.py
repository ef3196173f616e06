"""Every client tool, with its defaults, against the real seam-server on the committed bundle.

Run by CTest, which sets the binaries' paths (SEAM_SERVER_BINARY, SEAM_BENCH_BINARY,
SEAM_CLI_BINARY, SEAM_EVAL_BINARY) and SEAM_BIFURCATION_BUNDLE. The bundle's max_tokens is
tight (52), so a tool that sends a generic prompt instead of one the model lists in its
metadata fails every request: these tests pin that each tool builds its default observation
from the metadata, and that a run whose requests all fail says why and exits non-zero. Only
flags that bound the run's length are passed.
"""
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seam_server_process import running_server  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
BUNDLE = os.environ.get("SEAM_BIFURCATION_BUNDLE", str(ROOT / "model_export" / "bundles" / "bifurcation"))
# A prompt the bundle refuses: 46 bytes against its budget of 52 tokens with the state.
TOO_LONG = "pick up the red block and place it in the bowl"


def run(args, timeout=240, **kwargs):
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout, **kwargs)


@pytest.fixture(scope="module")
def target():
    with running_server(startup_timeout_s=60, model_args=["--model", BUNDLE]) as address:
        yield address


@pytest.fixture(scope="module")
def first_prompt():
    with open(os.path.join(BUNDLE, "manifest.json")) as f:
        prompts = json.load(f)["example_prompts"]
    assert prompts, "the committed bundle lists its task prompts"
    return prompts[0]


def test_seam_bench_load_defaults_succeed(target, first_prompt, tmp_path):
    report = tmp_path / "load.json"
    proc = run([os.environ["SEAM_BENCH_BINARY"], "load", "--target", target, "--duration", "2", "--quiet",
                "--json", report])
    assert proc.returncode == 0, proc.stderr
    level = json.loads(report.read_text())["levels"][0]
    assert level["ok"] > 0 and level["errors"] == 0 and level["warmup_errors"] == 0, level
    assert level["throughput_rps"] > 0
    settings = json.loads(report.read_text())["settings"]
    assert settings["prompt"] == first_prompt and settings["image_size"] == 16


def test_seam_bench_load_says_why_when_every_request_fails(target):
    proc = run([os.environ["SEAM_BENCH_BINARY"], "load", "--target", target, "--requests", "5", "--warmup", "1",
                "--quiet", "--prompt", TOO_LONG])
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "INVALID_ARGUMENT (6 requests): " in proc.stderr, proc.stderr
    assert "max_tokens" in proc.stderr and "every request failed" in proc.stderr, proc.stderr


def test_seam_bench_service_defaults_succeed():
    proc = run([os.environ["SEAM_BENCH_BINARY"], "service", "--model", BUNDLE, "--warmup", "1", "--repeats", "3"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "server total" in proc.stdout


def test_seam_cli_infer_defaults_succeed(target):
    proc = run([os.environ["SEAM_CLI_BINARY"], "infer", "--target", target])
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["shape"] == [30, 3]
    refused = run([os.environ["SEAM_CLI_BINARY"], "infer", "--target", target, "--prompt", TOO_LONG])
    assert refused.returncode == 3
    assert "INVALID_ARGUMENT" in refused.stderr and "max_tokens" in refused.stderr, refused.stderr


def test_seam_eval_defaults_succeed(target):
    # One episode per task and method instead of ten: the defaults otherwise.
    proc = run([os.environ["SEAM_EVAL_BINARY"], "--target", target, "--episodes-per-task", "1", "--quiet"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Success per task" in proc.stdout


def test_python_example_defaults_succeed(target):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "client" / "python"))
    with tempfile.TemporaryDirectory() as stubs:
        proc = run([sys.executable, "-m", "seam_client", "--target", target, "--requests", "2", "--stub-dir", stubs],
                   env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "== seam" in proc.stdout and "applied seam" in proc.stdout, proc.stdout


def _seam_entries(target):
    proc = run([os.environ["SEAM_CLI_BINARY"], "metadata", "--target", target])
    assert proc.returncode == 0, proc.stderr
    methods = {m["name"]: m for m in json.loads(proc.stdout)["guidance_methods"]}
    return methods["seam"], methods["seam-paper"]


def test_the_server_defaults_to_the_recommended_seam_and_keeps_the_papers_one_name_away(target):
    seam, paper = _seam_entries(target)
    # The recommended setting (docs/methods.md, "Choosing SEAM's setting").
    assert (seam["lambda"], seam["window"], seam["row_profile"], seam["taper"], seam["gate"], seam["schedule"]) == (
        0.3, 20, "exp", 5.0, 0.3, "linear")
    # The paper's: λ 0.1, M 20, flat rows, no gate.
    assert (paper["lambda"], paper["window"], paper["row_profile"], paper["gate"], paper["schedule"]) == (
        0.1, 20, "flat", 0.0, "linear")


def test_default_method_seam_paper_serves_the_papers_setting():
    with running_server(startup_timeout_s=60, model_args=["--model", BUNDLE, "--default-method", "seam-paper"]) as address:
        seam, paper = _seam_entries(address)
    assert (seam["lambda"], seam["row_profile"], seam["gate"]) == (0.1, "flat", 0.0)
    assert seam["lambda"] == paper["lambda"] and seam["row_profile"] == paper["row_profile"]
