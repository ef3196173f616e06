"""Tests of openpi_wire without a SEAM Server: the msgpack encoding of NumPy values (checked
against the exact map layout openpi-client sends), and OpenpiClient / healthz against a
small in-process WebSocket server written on raw sockets here."""

import base64
import hashlib
import socket
import struct
import threading

import msgpack
import numpy as np
import pytest

import openpi_wire

# --- the msgpack encoding -------------------------------------------------------------


@pytest.mark.parametrize("array", [
    np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3),
    np.linspace(-1, 1, 8, dtype=np.float32),
    np.linspace(-1, 1, 8, dtype=np.float64),
    np.array([-(2**62), 0, 2**62], dtype=np.int64),
    np.array([-3, 7], dtype=np.int16),
    np.array([True, False, True]),
    np.array(4.5),  # 0-d
    np.zeros((0, 3), dtype=np.float32),
    np.arange(12, dtype=np.float32).reshape(3, 4).T,  # not C-contiguous
    np.asfortranarray(np.arange(6, dtype=np.int32).reshape(2, 3)),
], ids=lambda a: f"{a.dtype.str}{list(a.shape)}")
def test_arrays_round_trip(array):
    back = openpi_wire.unpack(openpi_wire.pack({"x": array}))["x"]
    assert isinstance(back, np.ndarray)
    assert back.dtype == array.dtype
    assert back.shape == array.shape
    np.testing.assert_array_equal(back, array)


def test_array_wire_layout_is_openpis():
    array = np.arange(6, dtype=np.float32).reshape(3, 2).T  # [2, 3], Fortran-ordered view
    raw = msgpack.unpackb(openpi_wire.pack({"observation/state": array}), raw=False)
    assert list(raw) == ["observation/state"]  # top-level keys are text
    encoded = raw["observation/state"]
    assert encoded == {
        b"__ndarray__": True,
        b"data": np.ascontiguousarray(array).tobytes(),  # C order on the wire
        b"dtype": "<f4",
        b"shape": [2, 3],
    }
    # Keys are msgpack bin, the dtype is msgpack str, as openpi-client packs them.
    data = openpi_wire.pack(array)
    assert data[0] == 0x84  # fixmap of 4
    assert data[1:3] == bytes([0xC4, len(b"__ndarray__")])  # bin 8


def test_big_endian_arrays_keep_their_dtype():
    raw = msgpack.unpackb(openpi_wire.pack(np.arange(3, dtype=">f4")), raw=False)
    assert raw[b"dtype"] == ">f4"
    assert raw[b"data"] == np.arange(3, dtype=">f4").tobytes()


@pytest.mark.parametrize("value, dtype, data", [
    (np.int64(-5), "<i8", -5),
    (np.uint8(200), "|u1", 200),
    (np.bool_(True), "|b1", True),
    (np.float32(0.5), "<f4", 0.5),
])
def test_numpy_scalars_are_npgeneric(value, dtype, data):
    raw = msgpack.unpackb(openpi_wire.pack({"s": value}), raw=False)["s"]
    assert raw == {b"__npgeneric__": True, b"data": data, b"dtype": dtype}
    back = openpi_wire.unpack(openpi_wire.pack({"s": value}))["s"]
    assert type(back) is type(value)
    assert back == value


def test_subclasses_of_python_types_travel_natively():
    # msgpack packs float and str subclasses itself, so openpi's hook never sees them.
    raw = msgpack.unpackb(openpi_wire.pack([np.float64(0.25), np.str_("pick")]), raw=False)
    assert raw == [0.25, "pick"]
    assert type(raw[0]) is float and type(raw[1]) is str


@pytest.mark.parametrize("value", [
    np.zeros(2, dtype=np.complex64),
    np.array([object()], dtype=object),
    np.zeros(2, dtype="V4"),
    np.complex128(1 + 2j),
])
def test_object_void_and_complex_are_refused(value):
    with pytest.raises(ValueError, match="refuses dtype"):
        openpi_wire.pack({"x": value})


def test_other_unknown_types_are_refused():
    with pytest.raises(TypeError):
        openpi_wire.pack({"x": object()})


def test_plain_values_and_nesting_round_trip():
    obs = {
        "images": {"cam_high": np.ones((2, 2, 3), np.uint8), "cam_low": None},
        "state": [1, 2.5, -3],
        "prompt": "fold the towel",
        "raw": b"\x00\xff",
        "seam/reset": True,
    }
    back = openpi_wire.unpack(openpi_wire.pack(obs))
    assert back["state"] == [1, 2.5, -3]
    assert back["prompt"] == "fold the towel"
    assert back["raw"] == b"\x00\xff"
    assert back["seam/reset"] is True
    assert back["images"]["cam_low"] is None
    np.testing.assert_array_equal(back["images"]["cam_high"], obs["images"]["cam_high"])


# --- a tiny WebSocket server for the client tests -------------------------------------

_GUID = b"258EAFA5-E914-47DA-95CA-C5AB0DC85B11"


def _read_exact(conn, n):
    out = b""
    while len(out) < n:
        chunk = conn.recv(n - len(out))
        if not chunk:
            raise ConnectionError("peer closed")
        out += chunk
    return out


def _send_frame(conn, opcode, payload):
    head = bytes([0x80 | opcode])  # FIN, unmasked (server to client)
    n = len(payload)
    if n < 126:
        head += bytes([n])
    elif n < 65536:
        head += bytes([126]) + struct.pack(">H", n)
    else:
        head += bytes([127]) + struct.pack(">Q", n)
    conn.sendall(head + payload)


def _recv_frame(conn):
    b0, b1 = _read_exact(conn, 2)
    n = b1 & 0x7F
    if n == 126:
        n = struct.unpack(">H", _read_exact(conn, 2))[0]
    elif n == 127:
        n = struct.unpack(">Q", _read_exact(conn, 8))[0]
    mask = _read_exact(conn, 4) if b1 & 0x80 else b"\0\0\0\0"
    payload = bytes(c ^ mask[i % 4] for i, c in enumerate(_read_exact(conn, n)))
    return b0 & 0x0F, payload


class FakeOpenpiServer:
    """Answers /healthz, upgrades anything else, sends metadata (with the Authorization
    header it saw), echoes observations in a result map, and fails an observation that has
    "fail": a text frame, then close code 1011, as the protocol says."""

    def __init__(self):
        self._listener = socket.create_server(("127.0.0.1", 0))
        self._listener.settimeout(0.1)  # so the accept loop sees close() promptly
        self.port = self._listener.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self._listener.close()

    def _serve(self):
        while not self._stop.is_set():
            try:
                conn, _ = self._listener.accept()
            except socket.timeout:
                continue
            conn.settimeout(10)
            with conn:
                try:
                    self._handle(conn)
                except OSError:  # the client went away or stalled
                    pass

    def _handle(self, conn):
        request = b""
        while b"\r\n\r\n" not in request:
            chunk = conn.recv(4096)
            if not chunk:
                return
            request += chunk
        lines = request.split(b"\r\n\r\n")[0].decode().split("\r\n")
        path = lines[0].split(" ")[1]
        headers = {k.strip().lower(): v.strip() for k, v in (line.split(":", 1) for line in lines[1:])}
        if path == "/healthz":
            conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: text/plain\r\nContent-Length: 3\r\n"
                         b"Connection: close\r\n\r\nOK\n")
            return
        accept = base64.b64encode(hashlib.sha1(headers["sec-websocket-key"].encode() + _GUID).digest())
        conn.sendall(b"HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                     b"Sec-WebSocket-Accept: " + accept + b"\r\n\r\n")
        _send_frame(conn, 0x2, openpi_wire.pack({"path": path, "authorization": headers.get("authorization")}))
        while True:
            opcode, payload = _recv_frame(conn)
            if opcode == 0x8:
                _send_frame(conn, 0x8, payload[:2])
                return
            obs = openpi_wire.unpack(payload)
            if obs.get("fail"):
                _send_frame(conn, 0x1, "observation/state: missing".encode())
                _send_frame(conn, 0x8, struct.pack(">H", 1011))
                _recv_frame(conn)  # the client's close reply
                return
            _send_frame(conn, 0x2, openpi_wire.pack({"actions": np.full((2, 3), 0.5, np.float32), "echo": obs}))


@pytest.fixture
def server():
    s = FakeOpenpiServer()
    yield s
    s.close()


def test_client_reads_metadata_and_infers(server):
    with openpi_wire.OpenpiClient(f"ws://127.0.0.1:{server.port}/?execute=5", timeout=10) as client:
        assert client.metadata == {"path": "/?execute=5", "authorization": None}
        for step in range(2):
            result = client.infer({"observation/state": np.arange(8, dtype=np.float64), "step": np.int64(step)})
            np.testing.assert_array_equal(result["actions"], np.full((2, 3), 0.5, np.float32))
            np.testing.assert_array_equal(result["echo"]["observation/state"], np.arange(8, dtype=np.float64))
            assert result["echo"]["step"] == step and isinstance(result["echo"]["step"], np.int64)


def test_client_sends_the_api_key_header(server):
    with openpi_wire.OpenpiClient(f"ws://127.0.0.1:{server.port}", api_key="s3cret", timeout=10) as client:
        assert client.metadata["authorization"] == "Api-Key s3cret"


def test_text_frame_raises_with_the_close_code(server):
    client = openpi_wire.OpenpiClient(f"ws://127.0.0.1:{server.port}", timeout=10)
    with pytest.raises(openpi_wire.OpenpiServerError) as info:
        client.infer({"fail": True})
    assert info.value.message == "observation/state: missing"
    assert str(info.value) == "observation/state: missing"
    assert info.value.close_code == 1011
    client.close()  # after the server closed: must not raise
    client.close()


def test_healthz(server):
    assert openpi_wire.healthz("127.0.0.1", server.port) == (200, "OK\n")
