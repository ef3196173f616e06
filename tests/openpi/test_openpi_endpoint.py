"""seam-server's openpi endpoint (--openpi-listen) end to end, against the real binary.

Run by CTest, which sets SEAM_SERVER_BINARY and SEAM_TEST_DATA_DIR. The client is
openpi_wire.OpenpiClient, which encodes arrays as openpi's msgpack_numpy packer does; the gRPC
side uses the repository's Python client (client/python/seam_client). The tiny bundle has
no robot profile, so its keys are observation/<camera>, observation/state and prompt.
"""
import contextlib
import os
import signal
import socket
import ssl
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import websocket

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "client" / "python"))
import openpi_wire  # noqa: E402
import seam_client  # noqa: E402

CAMERAS = ("base_0_rgb", "left_wrist_0_rgb", "right_wrist_0_rgb")
H, K, DIMS = 50, 10, 7


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def server_process(*extra, token=None):
    """seam-server on the tiny bundle with the openpi endpoint on; yields its ports."""
    binary = os.environ["SEAM_SERVER_BINARY"]
    bundle = os.path.join(os.environ["SEAM_TEST_DATA_DIR"], "tiny")
    with tempfile.TemporaryDirectory() as tmp:
        port_file = os.path.join(tmp, "port")
        ports = {"openpi": free_port(), "metrics": free_port()}
        env = dict(os.environ)
        env.pop("SEAM_AUTH_TOKEN", None)
        args = [binary, "--model", bundle, "--listen", "127.0.0.1:0", "--port-file", port_file,
                "--metrics", f"127.0.0.1:{ports['metrics']}", "--openpi-listen", f"127.0.0.1:{ports['openpi']}",
                "--log-level", "warn", *extra]
        if token is not None:
            token_file = os.path.join(tmp, "token")
            Path(token_file).write_text(token + "\n")
            args += ["--auth-token-file", token_file]
        proc = subprocess.Popen(args, env=env)
        deadline = time.monotonic() + 60
        while not (os.path.exists(port_file) and open(port_file).read().strip()):
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                pytest.fail("seam-server did not start")
            time.sleep(0.05)
        ports["grpc"] = int(open(port_file).read())
        ports["proc"] = proc
        try:
            yield ports
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                assert proc.wait(timeout=30) == 0


@pytest.fixture(scope="module")
def server():
    with server_process() as ports:
        yield ports


def uri(server, query=""):
    return f"ws://127.0.0.1:{server['openpi']}/" + (f"?{query}" if query else "")


def observation(rng, prompt="pick up the cube", **extra):
    obs = {f"observation/{c}": rng.integers(0, 256, (48, 64, 3), dtype=np.uint8) for c in CAMERAS}
    obs["observation/state"] = rng.uniform(-1, 1, 8).astype(np.float32)
    obs["prompt"] = prompt
    obs.update(extra)
    return obs


def grpc_client(server):
    stubs = seam_client.load_stubs(Path(tempfile.mkdtemp()) / "stubs")
    return seam_client.PolicyClient(f"127.0.0.1:{server['grpc']}", deadline_s=30, stubs=stubs)


def grpc_fields(obs):
    return dict(prompt=obs["prompt"], state=obs["observation/state"],
                images={c: obs[f"observation/{c}"] for c in CAMERAS})


def expect_error(client_or_uri, obs, fragment):
    """The server answers `obs` with openpi's error: a text frame naming the problem, then 1011."""
    client = openpi_wire.OpenpiClient(client_or_uri) if isinstance(client_or_uri, str) else client_or_uri
    with pytest.raises(openpi_wire.OpenpiServerError) as error:
        client.infer(obs)
    assert fragment in error.value.message
    assert error.value.close_code == 1011
    return error.value


def test_metadata_comes_first_and_describes_the_bundle(server):
    with openpi_wire.OpenpiClient(uri(server)) as client:
        m = client.metadata
    assert (m["horizon"], m["action_dim"], m["execute_steps"]) == (H, DIMS, K)
    assert m["protocol"] == "openpi" and m["robot_profile"] == "generic"
    assert {"baseline", "seam", "rtc", "rtc-nojac", "bid"} <= set(m["methods"])
    keys = m["observation_keys"]
    assert keys["observation/state"] == {"shape": [8], "dtype": "<f4", "required": True}
    assert keys["prompt"]["required"] and keys["observation/base_0_rgb"]["shape"] == [-1, -1, 3]


def test_healthz_on_the_same_port(server):
    assert openpi_wire.healthz("127.0.0.1", server["openpi"]) == (200, "OK\n")


def test_chunks_chain_over_one_connection_and_seam_joins_them(server):
    rng = np.random.default_rng(0)
    obs = observation(rng)
    # seam-paper: the default's gate lets go of a random-weight model's chunks, which never
    # agree with the previous one; the paper's setting always pulls.
    with openpi_wire.OpenpiClient(uri(server, "method=seam-paper")) as seam, \
            openpi_wire.OpenpiClient(uri(server, "method=baseline")) as base:
        first = seam.infer({**obs, "seam/seed": 3})
        assert first["actions"].shape == (H, DIMS) and first["actions"].dtype == np.float32
        assert first["seam"]["episode"] == "first request of the connection"
        assert first["seam"]["applied"] != "seam" and first["seam"]["skipped_reason"]
        assert "prev_total_ms" not in first["server_timing"] and first["server_timing"]["infer_ms"] > 0
        second = seam.infer({**obs, "seam/seed": 4})
        assert second["seam"]["applied"] == "seam"
        assert second["seam"]["episode"] == "continue" and second["seam"]["window"] == 20
        assert second["server_timing"]["prev_total_ms"] >= first["server_timing"]["infer_ms"]
        assert second["chunk_id"] != first["chunk_id"]

        # The same two calls without SEAM: the plain policy ignores the previous chunk.
        base.infer({**obs, "seam/seed": 3})
        plain = base.infer({**obs, "seam/seed": 4})
        assert plain["seam"]["requested"] == "baseline" and plain["seam"]["applied"] == "baseline"
    tail = first["actions"][K:]
    gap = lambda r: np.abs(r["actions"][:20] - tail[:20]).mean()  # noqa: E731
    assert gap(second) < gap(plain)


def test_same_observation_seed_and_tail_give_the_grpc_actions(server):
    rng = np.random.default_rng(1)
    obs = observation(rng)
    with openpi_wire.OpenpiClient(uri(server)) as client:
        first = client.infer({**obs, "seam/seed": 11})
        second = client.infer({**obs, "seam/seed": 12})
    with grpc_client(server) as grpc:
        g_first = grpc.infer(method="seam", seed=11, **grpc_fields(obs))
        g_second = grpc.infer(method="seam", seed=12, previous_tail=g_first.actions[K:], **grpc_fields(obs))
    np.testing.assert_array_equal(first["actions"], g_first.actions)
    # The openpi session keeps the tail normalized; gRPC's previous_tail is normalized again
    # from robot units, hence float rounding only.
    np.testing.assert_allclose(second["actions"], g_second.actions, atol=1e-4, rtol=0)


def test_execute_steps_from_the_uri_and_the_observation(server):
    rng = np.random.default_rng(2)
    obs = observation(rng)
    with openpi_wire.OpenpiClient(uri(server, "method=seam-paper&execute=5&lambda=0.2&window=8")) as client:
        assert client.metadata["execute_steps"] == 5
        first = client.infer({**obs, "seam/seed": 1})
        second = client.infer({**obs, "seam/seed": 2})
        third = client.infer({**obs, "seam/seed": 3, "seam/executed": np.int64(12)})
    assert (second["seam"]["lambda"], second["seam"]["window"]) == (0.2, 8)
    # The join follows K = 5, then seam/executed = 12: SEAM pulls toward those rows.
    near = lambda r, prev, k: np.abs(r["actions"][:8] - prev["actions"][k:k + 8]).mean()  # noqa: E731
    assert near(second, first, 5) < near(second, first, 10)
    assert near(third, second, 12) < near(third, second, 5)


@pytest.mark.parametrize("rule", ["new connection", "seam/reset", "prompt", "idle gap"])
def test_a_new_episode_starts_fresh(server, rule):
    rng = np.random.default_rng(3)
    obs = observation(rng)
    expected = {"new connection": "first request of the connection", "seam/reset": "seam/reset",
                "prompt": "the prompt changed", "idle gap": "idle gap"}[rule]
    with openpi_wire.OpenpiClient(uri(server, "gap_ms=300")) as client:
        client.infer(obs)
        if rule == "new connection":
            client.close()
            client = openpi_wire.OpenpiClient(uri(server, "gap_ms=300"))
            result = client.infer(obs)
        elif rule == "seam/reset":
            result = client.infer({**obs, "seam/reset": True})
        elif rule == "prompt":
            obs = {**obs, "prompt": "put it back"}
            result = client.infer(obs)
        else:
            time.sleep(0.6)
            result = client.infer(obs)
        assert result["seam"]["episode"] == expected
        assert result["seam"]["applied"] != "seam", "a new episode has no tail to join"
        # ...and the episode after the boundary is joined again.
        after = client.infer(obs)["seam"]
        assert (after["episode"], after["applied"]) == ("continue", "seam")
        client.close()


@pytest.mark.parametrize("case,fragment", [
    ("missing state", "observation/state"),
    ("state shape", "observation/state"),
    ("image dtype", "observation/base_0_rgb"),
    ("non-finite state", "observation/state"),
    ("unknown method", "seam/method"),
    ("missing prompt", "prompt"),
])
def test_errors_are_a_text_frame_then_1011_and_the_server_stays_up(server, case, fragment):
    rng = np.random.default_rng(4)
    obs = observation(rng)
    if case == "missing state":
        del obs["observation/state"]
    elif case == "state shape":
        obs["observation/state"] = np.zeros(5, np.float32)
    elif case == "image dtype":
        obs["observation/base_0_rgb"] = np.zeros((8, 8, 3), np.int16)
    elif case == "non-finite state":
        obs["observation/state"][2] = np.nan
    elif case == "unknown method":
        obs["seam/method"] = "smooth-please"
    elif case == "missing prompt":
        del obs["prompt"]
    expect_error(uri(server), obs, fragment)
    assert openpi_wire.healthz("127.0.0.1", server["openpi"]) == (200, "OK\n")
    with openpi_wire.OpenpiClient(uri(server)) as client:
        assert client.infer(observation(rng))["actions"].shape == (H, DIMS)


def count_requests(server, code):
    """seam_protocol_requests_total{protocol="openpi", code=...} from /metrics."""
    text = urllib.request.urlopen(f"http://127.0.0.1:{server['metrics']}/metrics", timeout=10).read().decode()
    lines = [line for line in text.splitlines() if line.startswith("seam_protocol_requests_total{")
             and 'protocol="openpi"' in line and f'code="{code}"' in line]
    return float(lines[0].split()[-1]) if lines else 0.0


def test_a_batch_of_four_rows_each_as_it_would_be_alone(server):
    rng = np.random.default_rng(20)
    rows = [observation(rng, prompt=f"task {i}", **{"seam/seed": 40 + i}) for i in range(4)]
    with openpi_wire.OpenpiClient(uri(server)) as client:
        assert client.metadata["max_batch"] == 32  # batched frames accepted, the default limit
        result = client.infer_batch(rows)
    assert result["actions"].shape == (4, H, DIMS) and result["actions"].dtype == np.float32
    assert len(result["chunk_id"]) == 4 and len(set(result["chunk_id"])) == 4
    assert [r["episode"] for r in result["seam"]] == ["first request of the row"] * 4
    assert all(r["requested"] == "seam" and r["applied"] != "seam" for r in result["seam"])
    assert result["server_timing"]["infer_ms"] > 0
    # The rows were queued as four requests, and the scheduler batched them together.
    assert len(result["server_timing"]["model_batch"]) == 4
    assert max(result["server_timing"]["model_batch"]) >= 2
    # Each row is what the same observation and seed give alone on a fresh connection.
    for i in (0, 3):
        with openpi_wire.OpenpiClient(uri(server)) as alone:
            np.testing.assert_allclose(result["actions"][i], alone.infer(rows[i])["actions"], atol=1e-5, rtol=0)


def test_each_row_is_its_own_seam_episode(server):
    rng = np.random.default_rng(21)
    base = [observation(rng, prompt=f"task {i}") for i in range(4)]
    with openpi_wire.OpenpiClient(uri(server, "gap_ms=400")) as client:
        client.infer_batch([{**o, "seam/seed": 1} for o in base])  # every row's first chunk
        second = client.infer_batch([
            {**base[0], "seam/seed": 2, "seam/executed": 12},
            {**base[1], "seam/seed": 2, "seam/reset": True},
            {**base[2], "seam/seed": 2, "prompt": "another task"},
            {**base[3], "seam/seed": 2, "seam/method": "baseline"},
        ])
        episodes = [r["episode"] for r in second["seam"]]
        assert episodes == ["continue", "seam/reset", "the prompt changed", "continue"]
        assert [r["applied"] for r in second["seam"]] == ["seam", "baseline", "baseline", "baseline"]
        assert second["seam"][3]["requested"] == "baseline"
        # Row 0 joined its own previous chunk, at its own seam/executed: the same two calls on a
        # connection of their own give the same actions.
        with openpi_wire.OpenpiClient(uri(server)) as alone:
            alone.infer({**base[0], "seam/seed": 1})
            chained = alone.infer({**base[0], "seam/seed": 2, "seam/executed": 12})
        np.testing.assert_allclose(second["actions"][0], chained["actions"], atol=1e-4, rtol=0)
        # Rows 1 and 2 started fresh and are joined again on the next frame; a smaller batch
        # ends the episodes of the rows past it, so a row that comes back starts over.
        third = client.infer_batch([{**base[0], "seam/seed": 3}, {**base[1], "seam/seed": 3}])
        assert [r["episode"] for r in third["seam"]] == ["continue", "continue"]
        assert [r["applied"] for r in third["seam"]] == ["seam", "seam"]
        fourth = client.infer_batch([{**o, "seam/seed": 4} for o in base[:3]])
        assert [r["episode"] for r in fourth["seam"]] == ["continue", "continue", "first request of the row"]
        # The idle gap is each row's too.
        time.sleep(0.8)
        fifth = client.infer_batch([{**o, "seam/seed": 5} for o in base[:2]])
        assert [r["episode"] for r in fifth["seam"]] == ["idle gap", "idle gap"]


def test_single_frames_keep_their_own_episode_between_batches(server):
    rng = np.random.default_rng(22)
    obs = observation(rng)
    with openpi_wire.OpenpiClient(uri(server)) as client:
        first = client.infer({**obs, "seam/seed": 1})
        batch = client.infer_batch([{**obs, "seam/seed": 7}, {**obs, "seam/seed": 8}])
        second = client.infer({**obs, "seam/seed": 2})
    assert batch["actions"].shape == (2, H, DIMS)
    assert second["actions"].shape == (H, DIMS) and isinstance(second["chunk_id"], int)
    assert isinstance(second["seam"], dict) and isinstance(second["server_timing"]["model_batch"], int)
    assert (second["seam"]["episode"], second["seam"]["applied"]) == ("continue", "seam")
    # Joined to the single frames' own last chunk, not to a batch row's.
    with openpi_wire.OpenpiClient(uri(server)) as alone:
        alone.infer({**obs, "seam/seed": 1})
        chained = alone.infer({**obs, "seam/seed": 2})
    np.testing.assert_allclose(second["actions"], chained["actions"], atol=1e-4, rtol=0)
    assert first["chunk_id"] not in batch["chunk_id"]


@pytest.mark.parametrize("case,fragment", [
    ("missing state", "batch[3]: observation/state: missing"),
    ("not a map", "batch[1]: expected an observation map; got int"),
    ("empty", "batch: empty"),
    ("not a list", "batch: expected a list of observation maps; got str"),
    ("unknown method", "batch[2]: seam/method"),
    ("executed past H", "batch[1]: seam/executed: 99 is more than the chunk's 50 actions"),
])
def test_a_refused_batch_names_its_element_and_runs_no_row(server, case, fragment):
    rng = np.random.default_rng(23)
    rows = [observation(rng) for _ in range(4)]
    if case == "missing state":
        del rows[3]["observation/state"]
    elif case == "not a map":
        rows[1] = 7
    elif case == "empty":
        rows = []
    elif case == "unknown method":
        rows[2]["seam/method"] = "smooth-please"
    elif case == "executed past H":
        rows[1]["seam/executed"] = 99
    frame = "not a list" if case == "not a list" else rows
    ok, invalid = count_requests(server, "OK"), count_requests(server, "INVALID_ARGUMENT")
    client = openpi_wire.OpenpiClient(uri(server))
    with pytest.raises(openpi_wire.OpenpiServerError) as error:
        client._ws.send_binary(openpi_wire.pack({"batch": frame}))
        client._receive()
    assert fragment in error.value.message
    assert error.value.close_code == 1011
    # Nothing was half-applied: no row of the refused frame reached the model.
    assert count_requests(server, "OK") == ok
    assert count_requests(server, "INVALID_ARGUMENT") == invalid + 1


def test_the_batch_size_limit():
    with server_process("--openpi-max-batch", "3") as s:
        rng = np.random.default_rng(24)
        with openpi_wire.OpenpiClient(uri(s)) as client:
            assert client.metadata["max_batch"] == 3
            assert client.infer_batch([observation(rng) for _ in range(3)])["actions"].shape == (3, H, DIMS)
        error = None
        with pytest.raises(openpi_wire.OpenpiServerError) as error:
            openpi_wire.OpenpiClient(uri(s)).infer_batch([observation(rng) for _ in range(4)])
        assert "batch: 4 observations, more than this server's --openpi-max-batch 3" in error.value.message
        assert error.value.close_code == 1011
    bundle = os.path.join(os.environ["SEAM_TEST_DATA_DIR"], "tiny")
    refused = subprocess.run([os.environ["SEAM_SERVER_BINARY"], "--model", bundle, "--openpi-max-batch", "0"],
                             capture_output=True, text=True, timeout=60)
    assert refused.returncode != 0 and "--openpi-max-batch" in refused.stdout + refused.stderr


def test_bytes_that_are_not_msgpack_or_a_text_frame(server):
    for send in (lambda ws: ws.send_binary(b"\xc1\xc1\xc1"), lambda ws: ws.send("hello")):
        client = openpi_wire.OpenpiClient(uri(server))
        send(client._ws)
        with pytest.raises(openpi_wire.OpenpiServerError) as error:
            client._receive()
        assert error.value.close_code == 1011
        assert "msgpack" in error.value.message


def test_uri_options_are_checked_at_the_upgrade(server):
    with pytest.raises(websocket.WebSocketBadStatusException) as error:
        openpi_wire.OpenpiClient(uri(server, "methd=seam"))
    assert error.value.status_code == 400
    with pytest.raises(websocket.WebSocketBadStatusException) as error:
        openpi_wire.OpenpiClient(uri(server, "lambda=2"))
    assert error.value.status_code == 400


def test_metrics_count_the_endpoint_by_protocol(server):
    def count(code):
        text = urllib.request.urlopen(f"http://127.0.0.1:{server['metrics']}/metrics", timeout=10).read().decode()
        lines = [line for line in text.splitlines() if line.startswith("seam_protocol_requests_total{")
                 and 'protocol="openpi"' in line and f'code="{code}"' in line]
        return float(lines[0].split()[-1]) if lines else 0.0

    rng = np.random.default_rng(5)
    ok, invalid = count("OK"), count("INVALID_ARGUMENT")
    with openpi_wire.OpenpiClient(uri(server)) as client:
        client.infer(observation(rng))
    bad = observation(rng)
    del bad["prompt"]
    expect_error(uri(server), bad, "prompt")
    assert count("OK") == ok + 1
    assert count("INVALID_ARGUMENT") == invalid + 1


def test_limits_auth_oversize_connections_handshake_and_drain():
    with server_process("--max-message-mb", "1", "--openpi-max-connections", "3", "--max-steps", "2000",
                        "--openpi-handshake-timeout-ms", "500", token="fleet-key") as s:
        # The Api-Key is checked at the upgrade.
        for key in (None, "wrong"):
            with pytest.raises(websocket.WebSocketBadStatusException) as error:
                openpi_wire.OpenpiClient(uri(s), api_key=key)
            assert error.value.status_code == 401
        rng = np.random.default_rng(6)
        # A frame over --max-message-mb is closed with 1009.
        big = openpi_wire.OpenpiClient(uri(s), api_key="fleet-key")
        with pytest.raises(openpi_wire.OpenpiServerError) as error:
            big.infer({**observation(rng), "padding": np.zeros(2 << 20, np.uint8)})
        assert error.value.close_code == 1009
        # The connection limit: the fourth open connection is refused with 503.
        a = openpi_wire.OpenpiClient(uri(s), api_key="fleet-key")
        b = openpi_wire.OpenpiClient(uri(s), api_key="fleet-key")
        slow = openpi_wire.OpenpiClient(uri(s, "steps=1000"), api_key="fleet-key")
        with pytest.raises(websocket.WebSocketBadStatusException) as error:
            openpi_wire.OpenpiClient(uri(s), api_key="fleet-key")
        assert error.value.status_code == 503
        b.close()
        # A TCP connection that never sends its upgrade is closed after the handshake timeout.
        raw = socket.create_connection(("127.0.0.1", s["openpi"]), timeout=5)
        start = time.monotonic()
        assert raw.recv(1) == b""
        assert time.monotonic() - start < 3
        raw.close()
        # SIGTERM: an idle connection is closed with 1001 at once; one with a request in
        # flight (1000 Euler steps) gets its result first, then 1001; the server exits 0.
        assert a.infer(observation(rng))["actions"].shape == (H, DIMS)
        started = time.monotonic()
        slow.infer(observation(rng))
        compute_s = time.monotonic() - started
        slow._ws.send_binary(openpi_wire.pack(observation(rng)))
        time.sleep(min(0.2, compute_s / 4))
        s["proc"].send_signal(signal.SIGTERM)
        with pytest.raises(openpi_wire.OpenpiServerError) as error:
            a._receive()
        assert error.value.close_code == 1001
        assert slow._receive()["actions"].shape == (H, DIMS), "the in-flight request is answered"
        with pytest.raises(openpi_wire.OpenpiServerError) as error:
            slow._receive()
        assert error.value.close_code == 1001
        assert s["proc"].wait(timeout=30) == 0


def test_wss_with_the_grpc_certificate_flags_and_client_certificates(tmp_path):
    """--tls-cert/--tls-key serve wss://; --tls-client-ca requires a client certificate."""
    script = (
        "set -e; exec >openssl.log 2>&1; "
        "openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 1 -subj /CN=seam-test-ca; "
        "printf 'subjectAltName=IP:127.0.0.1,DNS:localhost\\n' > san.ext; "
        "openssl req -newkey rsa:2048 -nodes -keyout server.key -out server.csr -subj /CN=localhost; "
        "openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 1 "
        "-extfile san.ext; "
        "openssl req -newkey rsa:2048 -nodes -keyout client.key -out client.csr -subj /CN=robot-7; "
        "openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out client.pem -days 1")
    subprocess.run(["bash", "-c", script], cwd=tmp_path, check=True)
    d = str(tmp_path)
    with server_process("--tls-cert", f"{d}/server.pem", "--tls-key", f"{d}/server.key",
                        "--tls-client-ca", f"{d}/ca.pem") as s:
        wss = f"wss://127.0.0.1:{s['openpi']}/"
        trusted = {"ca_certs": f"{d}/ca.pem", "certfile": f"{d}/client.pem", "keyfile": f"{d}/client.key"}
        with openpi_wire.OpenpiClient(wss, sslopt=trusted) as client:
            assert client.metadata["protocol"] == "openpi"
            assert client.infer(observation(np.random.default_rng(7)))["actions"].shape == (H, DIMS)
        # No client certificate: the TLS handshake is refused before any frame.
        with pytest.raises((ssl.SSLError, OSError, websocket.WebSocketException)):
            openpi_wire.OpenpiClient(wss, sslopt={"ca_certs": f"{d}/ca.pem"}, timeout=10).infer({})
        # Plain ws:// on the TLS port gets nothing it can use.
        with pytest.raises((OSError, websocket.WebSocketException)):
            openpi_wire.OpenpiClient(uri(s), timeout=10)
