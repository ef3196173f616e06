"""Tests of the Python example client without a SEAM Server: stub generation, request
building, tensors, and one round trip against an in-process fake servicer."""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from concurrent import futures
from pathlib import Path

import grpc
import numpy as np
import pytest

import seam_client


@pytest.fixture(scope="module")
def stub_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("stubs")


@pytest.fixture(scope="module")
def stubs(stub_cache):
    return seam_client.load_stubs(stub_cache)


def test_stubs_are_generated_into_the_cache(stubs, stub_cache):
    stub_dir = seam_client.ensure_stubs(stub_cache)
    assert str(stub_dir) == stubs.directory
    assert stub_dir.parent == stub_cache
    for module in ("seam/v1/policy_pb2.py", "seam/v1/policy_pb2_grpc.py",
                   "seam_health/v1/health_pb2.py", "seam_health/v1/health_pb2_grpc.py"):
        assert (stub_dir / module).is_file(), module
    # Nothing half-built is left behind.
    assert [p.name for p in stub_cache.iterdir()] == [stub_dir.name]
    # The contract's messages and service are there.
    pb2 = stubs.policy_pb2
    assert pb2.DESCRIPTOR.package == "seam.v1"
    assert set(pb2.DESCRIPTOR.services_by_name["PolicyService"].methods_by_name) == {
        "GetMetadata", "Infer", "StartSession", "EndSession"}
    assert stubs.health_pb2.DESCRIPTOR.package == "grpc.health.v1"
    assert hasattr(stubs.policy_pb2_grpc, "PolicyServiceStub")


def test_stubs_are_reused_not_regenerated(stubs, stub_cache):
    marker = seam_client.ensure_stubs(stub_cache) / "seam" / "v1" / "policy_pb2.py"
    before = marker.stat().st_mtime_ns
    assert seam_client.ensure_stubs(stub_cache) == marker.parents[2]
    assert marker.stat().st_mtime_ns == before


def test_generation_into_an_empty_dir(tmp_path):
    used = seam_client.generate_stubs(tmp_path)
    assert used in ("protoc + grpc_python_plugin", "grpc_tools.protoc")
    assert (tmp_path / "seam" / "v1" / "policy_pb2_grpc.py").is_file()


def test_proto3_optional_presence_survives(stubs):
    guidance = stubs.policy_pb2.GuidanceParams()
    assert not guidance.HasField("lambda")
    setattr(guidance, "lambda", 0.0)  # an explicit 0 differs from "use the default"
    assert guidance.HasField("lambda")
    parsed = stubs.policy_pb2.GuidanceParams.FromString(guidance.SerializeToString())
    assert parsed.HasField("lambda")


def test_tensor_round_trip_and_errors(stubs):
    pb2 = stubs.policy_pb2
    values = np.arange(6, dtype=np.float64).reshape(2, 3)
    tensor = seam_client.make_tensor(pb2, values, np.float32, "tail")
    assert tensor.dtype == pb2.DATA_TYPE_FLOAT32
    assert list(tensor.shape) == [2, 3]
    assert len(tensor.data) == 24
    assert tensor.data[:4] == np.float32(0).tobytes()
    np.testing.assert_array_equal(seam_client.tensor_to_numpy(tensor, "tail"), values)

    tensor.data = tensor.data[:-1]
    with pytest.raises(ValueError, match="tail: data has 23 bytes"):
        seam_client.tensor_to_numpy(tensor, "tail")
    with pytest.raises(ValueError, match="NaN"):
        seam_client.make_tensor(pb2, [np.nan], np.float32, "state")
    with pytest.raises(ValueError, match="not a seam.v1 tensor dtype"):
        seam_client.make_tensor(pb2, [1], np.int16, "x")


def test_build_infer_request(stubs):
    pb2 = stubs.policy_pb2
    rgb = np.zeros((4, 5, 3), dtype=np.uint8)
    png = b"\x89PNG\r\n\x1a\n..."
    tail = np.ones((3, 7), dtype=np.float32)
    request = seam_client.build_infer_request(
        pb2, prompt="open the drawer", images={"base_0_rgb": rgb, "left_wrist_0_rgb": png},
        state=np.zeros(8, dtype=np.float64), method="seam", seed=5, previous_tail=tail,
        num_steps=10, lam=0.1, window=20, dims="position", request_id="r-1")
    obs = request.observation
    assert obs.prompt == "open the drawer"
    assert [i.camera for i in obs.images] == ["base_0_rgb", "left_wrist_0_rgb"]
    assert obs.images[0].WhichOneof("content") == "pixels"
    assert list(obs.images[0].pixels.shape) == [4, 5, 3]
    assert obs.images[0].pixels.dtype == pb2.DATA_TYPE_UINT8
    assert obs.images[1].WhichOneof("content") == "encoded"
    assert obs.images[1].encoded == png
    assert obs.state.dtype == pb2.DATA_TYPE_FLOAT64
    assert request.WhichOneof("prior") == "previous_tail"
    assert list(request.previous_tail.shape) == [3, 7]
    assert request.WhichOneof("noise") == "seed" and request.seed == 5
    assert request.guidance.method == pb2.GUIDANCE_METHOD_SEAM
    assert getattr(request.guidance, "lambda") == pytest.approx(0.1)
    assert request.guidance.window == 20
    assert request.guidance.dims == "position"
    assert request.num_steps == 10
    assert request.request_id == "r-1"

    baseline = seam_client.build_infer_request(pb2, method="baseline",
                                               session=("s-1", 4, 10))
    assert baseline.guidance.method == pb2.GUIDANCE_METHOD_NONE
    assert baseline.WhichOneof("prior") == "session"
    assert baseline.session.chunk_id == 4 and baseline.session.executed_actions == 10
    assert baseline.WhichOneof("noise") is None
    assert not baseline.guidance.HasField("lambda")
    assert not baseline.HasField("num_steps")


def test_build_infer_request_rejects_bad_inputs(stubs):
    pb2 = stubs.policy_pb2
    with pytest.raises(ValueError, match=r"images\['cam'\]"):
        seam_client.build_infer_request(pb2, images={"cam": np.zeros((4, 4), np.uint8)})
    with pytest.raises(ValueError, match="uint8"):
        seam_client.build_infer_request(pb2, images={"cam": np.zeros((4, 4, 3), np.float32)})
    with pytest.raises(ValueError, match="method"):
        seam_client.build_infer_request(pb2, method="rtc")
    with pytest.raises(ValueError, match="previous_tail"):
        seam_client.build_infer_request(pb2, previous_tail=np.zeros(7))
    with pytest.raises(ValueError, match="exclusive"):
        seam_client.build_infer_request(pb2, previous_tail=np.zeros((1, 7)), session=("s", 1, 1))


def test_service_config_balances_checks_health_and_retries_unavailable_only():
    config = json.loads(seam_client.service_config())
    assert config["loadBalancingConfig"] == [{"round_robin": {}}]
    assert config["healthCheckConfig"] == {"serviceName": ""}
    retry = config["methodConfig"][0]["retryPolicy"]
    assert retry["retryableStatusCodes"] == ["UNAVAILABLE"]
    # gRPC retries only the calls that are safe to repeat; Infer is left to PolicyClient.
    names = config["methodConfig"][0]["name"]
    assert {n["method"] for n in names} == {"GetMetadata", "StartSession", "EndSession"}
    assert all(n["service"] == "seam.v1.PolicyService" for n in names)
    assert retry["maxAttempts"] == 4
    assert retry["initialBackoff"] == "0.05s" and retry["maxBackoff"] == "1s"
    assert "healthCheckConfig" not in json.loads(seam_client.service_config(health_checking=False))


def test_no_retries_builds_a_channel_without_a_retry_policy(stubs):
    # gRPC refuses maxAttempts 1: max_retries=0 must mean no retryPolicy, not a broken channel.
    assert "methodConfig" not in json.loads(seam_client.service_config(max_retries=0))
    with seam_client.PolicyClient("127.0.0.1:1", deadline_s=0.3, max_retries=0, stubs=stubs) as client:
        with pytest.raises(grpc.RpcError) as error:
            client.metadata()
    assert error.value.code() in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)


def test_unreachable_server_fails_within_the_deadline(stubs):
    with seam_client.PolicyClient("127.0.0.1:1", deadline_s=0.5, stubs=stubs) as client:
        with pytest.raises(grpc.RpcError) as error:
            client.metadata()
    assert error.value.code() in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED)


def test_round_trip_against_a_fake_servicer(stubs):
    pb2, pb2_grpc = stubs.policy_pb2, stubs.policy_pb2_grpc
    seen = {}

    class Fake(pb2_grpc.PolicyServiceServicer):
        def GetMetadata(self, request, context):
            return pb2.ModelMetadata(model_name="fake", horizon=4, real_action_dim=2,
                                     default_execute_steps=2, cameras=["base_0_rgb"])

        def Infer(self, request, context):
            seen["request"] = request
            seen["time_remaining"] = context.time_remaining()
            actions = np.arange(8, dtype=np.float32).reshape(4, 2)
            return pb2.InferResponse(
                actions=seam_client.make_tensor(pb2, actions, np.float32, "actions"),
                chunk_id=7, seed=request.seed, request_id=request.request_id,
                timing=pb2.ServerTiming(total_us=1500, denoise_us=1000))

    server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
    pb2_grpc.add_PolicyServiceServicer_to_server(Fake(), server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        # The fake has no health service, so client-side health checking is off here.
        with seam_client.PolicyClient(f"127.0.0.1:{port}", deadline_s=5.0,
                                      health_checking=False, stubs=stubs) as client:
            meta = client.metadata()
            assert meta.model_name == "fake"
            result = client.infer(prompt="x", method="seam", seed=3, request_id="py-0",
                                  images={"base_0_rgb": np.zeros((2, 2, 3), np.uint8)},
                                  state=np.zeros(2, np.float32))
    finally:
        server.stop(None)
    assert result.response.chunk_id == 7
    assert result.actions.shape == (4, 2) and result.actions.dtype == np.float32
    assert result.actions[3, 1] == 7.0
    assert result.round_trip_ms > 0
    assert seen["request"].seed == 3
    assert 0 < seen["time_remaining"] <= 5.5  # the deadline reached the server
    assert "server" in seam_client.timing_line(result)


def test_only_seeded_infer_is_retried_on_unavailable(stubs):
    pb2, pb2_grpc = stubs.policy_pb2, stubs.policy_pb2_grpc
    calls = {"n": 0}

    class Flaky(pb2_grpc.PolicyServiceServicer):
        # Fails the first two Infer calls with UNAVAILABLE, as a draining replica would.
        def Infer(self, request, context):
            calls["n"] += 1
            if calls["n"] <= 2:
                context.abort(grpc.StatusCode.UNAVAILABLE, "draining")
            actions = np.zeros((2, 1), dtype=np.float32)
            return pb2.InferResponse(actions=seam_client.make_tensor(pb2, actions, np.float32, "actions"))

        def GetMetadata(self, request, context):
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "not retried either")

    server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
    pb2_grpc.add_PolicyServiceServicer_to_server(Flaky(), server)
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        with seam_client.PolicyClient(f"127.0.0.1:{port}", deadline_s=5.0, health_checking=False,
                                      stubs=stubs) as client:
            # Unseeded: one attempt, the UNAVAILABLE reaches the caller.
            with pytest.raises(grpc.RpcError) as err:
                client.infer(prompt="x", state=np.zeros(1, np.float32))
            assert err.value.code() == grpc.StatusCode.UNAVAILABLE and calls["n"] == 1
            # Seeded (seed 0 counts): sent again until it succeeds.
            result = client.infer(prompt="x", state=np.zeros(1, np.float32), seed=0)
            assert result.actions.shape == (2, 1) and calls["n"] == 3
            # Other codes are final.
            with pytest.raises(grpc.RpcError) as err:
                client.metadata()
            assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT
            calls["n"] = 0
            with seam_client.PolicyClient(f"127.0.0.1:{port}", deadline_s=5.0, health_checking=False,
                                          max_retries=1, stubs=stubs) as once:
                with pytest.raises(grpc.RpcError):  # two failures, one retry allowed
                    once.infer(prompt="x", state=np.zeros(1, np.float32), seed=4)
            assert calls["n"] == 2
    finally:
        server.stop(None)


def test_a_wheel_built_from_pyproject_carries_the_protos_and_works_without_the_checkout(tmp_path):
    # PEP 517's build hook of setuptools, called directly: no pip and no network needed. It
    # runs on a copy (links followed, as an sdist would), so the source tree stays clean.
    here = Path(__file__).resolve().parent
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(here / "pyproject.toml", src)
    shutil.copy(here / "README.md", src)
    shutil.copytree(here / "seam_client", src / "seam_client", ignore=shutil.ignore_patterns("__pycache__"))
    dist = tmp_path / "dist"
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    build = subprocess.run([sys.executable, "-c", "import sys; from setuptools import build_meta as b; "
                            "print(b.build_wheel(sys.argv[1]))", str(dist)],
                           cwd=src, capture_output=True, text=True, timeout=240, env=env)
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = dist / build.stdout.strip().splitlines()[-1]
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        policy = z.read("seam_client/protos/seam/v1/policy.proto").decode()
        z.extractall(tmp_path / "site")
    assert "seam_client/protos/grpc/health/v1/health.proto" in names
    assert "seam_client/__main__.py" in names
    # The files themselves, not links: the wheel's proto is the contract's text.
    assert policy == (here.parents[1] / "proto" / "seam" / "v1" / "policy.proto").read_text()
    # From the unpacked wheel alone (no checkout on the path), stubs are generated and load.
    probe = subprocess.run([sys.executable, "-c", "import sys, seam_client; "
                            "print(seam_client.__file__); "
                            "print(seam_client.load_stubs(sys.argv[1]).policy_pb2.InferRequest.DESCRIPTOR.full_name)",
                            str(tmp_path / "stubs")],
                           cwd=tmp_path, capture_output=True, text=True, timeout=120,
                           env={**env, "PYTHONPATH": str(tmp_path / "site")})
    assert probe.returncode == 0, probe.stderr[-2000:]
    module_file, full_name = probe.stdout.strip().splitlines()[-2:]
    assert module_file.startswith(str(tmp_path / "site")) and full_name == "seam.v1.InferRequest"
