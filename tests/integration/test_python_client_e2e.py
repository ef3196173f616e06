"""The Python example client (client/python/seam_client) against the real C++ seam-server.

Run by CTest (it sets SEAM_SERVER_BINARY and SEAM_TEST_DATA_DIR); starts the server on a free
loopback port with the tiny bundle and stops it with SIGTERM, expecting a clean exit.
"""
import sys
import tempfile
from pathlib import Path

import grpc
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "client" / "python"))
import seam_client  # noqa: E402
from seam_server_process import running_server  # noqa: E402


@pytest.fixture(scope="module")
def server():
    with running_server(startup_timeout_s=30) as target:
        yield target


@pytest.fixture(scope="module")
def client(server):
    stubs = seam_client.load_stubs(Path(tempfile.mkdtemp()) / "stubs")
    with seam_client.PolicyClient(server, deadline_s=30, stubs=stubs) as c:
        yield c


def test_metadata_and_health(client):
    meta = client.metadata()
    assert meta.model_config == "tiny"
    assert (meta.horizon, meta.real_action_dim, meta.state_dim) == (50, 7, 8)
    assert client.health() == "SERVING"


def test_baseline_and_seam_with_a_tail(client):
    meta = client.metadata()
    obs = seam_client.random_observation(meta, np.random.default_rng(0))
    first = client.infer(method="baseline", seed=3, **obs)
    assert first.actions.shape == (50, 7) and first.actions.dtype == np.float32
    tail = first.actions[10:]
    # The paper's setting: the server's default gates SEAM off for chunks that left the
    # prior, which a random-weight model's always do.
    guided = client.infer(method="seam-paper", seed=4, previous_tail=tail, **obs)
    plain = client.infer(method="baseline", seed=4, previous_tail=tail, **obs)
    assert guided.response.guidance.applied == client.stubs.policy_pb2.GUIDANCE_METHOD_SEAM
    # SEAM pulls the first M = 20 rows toward the tail it was given.
    gap = lambda r: np.abs(r.actions[:20] - tail[:20]).mean()  # noqa: E731
    assert gap(guided) < gap(plain)
    assert guided.response.timing.total_us > 0


def test_bad_input_is_invalid_argument_naming_the_field(client):
    meta = client.metadata()
    obs = seam_client.random_observation(meta, np.random.default_rng(1))
    request = seam_client.build_infer_request(client.stubs.policy_pb2, method="seam", seed=1, **obs)
    # The client refuses NaN itself; patch the bytes so the server's own check is exercised.
    request.observation.state.data = np.full(meta.state_dim, np.nan, dtype=np.float32).tobytes()
    with pytest.raises(grpc.RpcError) as error:
        client.infer_request(request)
    assert error.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "observation.state" in error.value.details()
