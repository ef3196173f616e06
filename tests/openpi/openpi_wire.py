"""The client side of openpi's remote-inference protocol, for SEAM's tests.

openpi's own client (openpi-client's WebsocketClientPolicy) needs websockets >= 11, which
Debian 12 does not package, so the tests speak the same protocol with websocket-client
(python3-websocket) and python3-msgpack instead. What goes on the wire is meant to be
byte-for-byte what openpi-client sends (its websocket_client_policy and msgpack_numpy
modules, as described here):

- pack(obj) / unpack(data): msgpack with NumPy arrays and scalars encoded as openpi's
  msgpack_numpy does. An ndarray becomes a map with byte-string keys
  {b"__ndarray__": True, b"data": C-order bytes, b"dtype": arr.dtype.str, b"shape": shape};
  a NumPy scalar that msgpack cannot pack natively becomes
  {b"__npgeneric__": True, b"data": value.item(), b"dtype": dtype.str}. Like openpi, the
  encoder is msgpack's `default` hook, so np.float64 (a float subclass) and np.str_ (a str
  subclass) travel as plain msgpack floats and strings. Object, void and complex dtypes
  are refused (ValueError), as openpi refuses them.
- OpenpiClient: one WebSocket connection; the server's first frame is the metadata, then
  infer() sends one observation and returns one result. A text frame from the server is an
  error: infer() raises OpenpiServerError carrying the text and the close code that follows.
- healthz(host, port): the plain HTTP GET /healthz the server answers on the same port.

Standard library, numpy, msgpack and websocket-client only; no state at module level.
"""

import http.client

import msgpack
import numpy as np
import websocket

__all__ = ["OpenpiClient", "OpenpiServerError", "healthz", "pack", "unpack"]

_REFUSED_KINDS = ("V", "O", "c")  # void, object, complex: openpi's packer refuses them too


def _encode(obj):
    """msgpack's `default` hook: called only for values msgpack cannot pack by itself."""
    if isinstance(obj, (np.ndarray, np.generic)) and obj.dtype.kind in _REFUSED_KINDS:
        raise ValueError(f"openpi's msgpack encoding refuses dtype {obj.dtype}")
    if isinstance(obj, np.ndarray):
        # tobytes() is C order whatever the array's own layout, which is what the receiver assumes.
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": list(obj.shape)}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    raise TypeError(f"cannot serialize {type(obj).__name__} object")


def _decode(obj):
    """msgpack's `object_hook`: turns the encoded maps back into NumPy values."""
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=tuple(obj[b"shape"]))
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


def pack(obj):
    """obj (dicts, lists, str, bytes, numbers, NumPy arrays and scalars) -> msgpack bytes."""
    return msgpack.packb(obj, default=_encode, use_bin_type=True)


def unpack(data):
    """msgpack bytes -> Python values, with encoded arrays and scalars rebuilt as NumPy ones.

    Arrays come back read-only, viewing the received bytes (as openpi's do)."""
    return msgpack.unpackb(data, raw=False, object_hook=_decode)


class OpenpiServerError(Exception):
    """The server answered with a text frame (its error message), then closed.

    close_code is the WebSocket close code it sent (1011 for an internal error), or None when
    no close frame came."""

    def __init__(self, message, close_code=None):
        super().__init__(message)
        self.message = message
        self.close_code = close_code


class OpenpiClient:
    """One connection to an openpi-protocol server; strictly one infer() at a time.

    uri: "ws://host:port", optionally with a path and query ("ws://h:p/?execute=5").
    api_key: sent as "Authorization: Api-Key <key>" on the upgrade request, as openpi does.
    timeout: seconds for the connect and for each receive.
    The constructor blocks until the server's metadata frame arrives (self.metadata)."""

    def __init__(self, uri, api_key=None, timeout=30.0, sslopt=None):
        headers = [f"Authorization: Api-Key {api_key}"] if api_key is not None else []
        # sslopt (wss:// only): websocket-client's TLS options, e.g. {"ca_certs": ...,
        # "certfile": ..., "keyfile": ...} for a private CA and a client certificate.
        self._ws = websocket.create_connection(uri, timeout=timeout, header=headers, sslopt=sslopt)
        try:
            self.metadata = self._receive()
        except BaseException:
            self._ws.shutdown()
            raise

    def infer(self, obs):
        """Sends one observation map, returns the server's result map."""
        self._ws.send_binary(pack(obs))
        return self._receive()

    def infer_batch(self, observations):
        """Sends {"batch": [obs_0, ...]} as one frame (openpi pull request 941's
        infer_batch); returns the result map, actions [B, H, action_dim]."""
        self._ws.send_binary(pack({"batch": list(observations)}))
        return self._receive()

    def close(self):
        """Closes politely (close frame, then the socket); safe to call twice."""
        if self._ws.connected:
            self._ws.close()
        else:
            self._ws.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _next_message(self):
        """The next data message, or a close frame, as (opcode, payload).

        websocket-client's recv_data() answers a close frame by sending one back and raises
        if the server has already closed the socket, as it may after failing a connection
        (close 1009 for an oversized message); the code it received would be lost. This loop
        answers it too, but keeps the code when the answer cannot be sent."""
        ws = self._ws
        while True:
            frame = ws.recv_frame()
            if frame.opcode in (websocket.ABNF.OPCODE_TEXT, websocket.ABNF.OPCODE_BINARY, websocket.ABNF.OPCODE_CONT):
                ws.cont_frame.validate(frame)
                ws.cont_frame.add(frame)
                if ws.cont_frame.is_fire(frame):
                    opcode, whole = ws.cont_frame.extract(frame)
                    return opcode, whole.data
            elif frame.opcode == websocket.ABNF.OPCODE_CLOSE:
                try:
                    ws.send_close()
                except OSError:
                    pass
                return frame.opcode, frame.data
            elif frame.opcode == websocket.ABNF.OPCODE_PING:
                ws.pong(frame.data)

    def _receive(self):
        opcode, data = self._next_message()
        if opcode == websocket.ABNF.OPCODE_BINARY:
            return unpack(data)
        if opcode == websocket.ABNF.OPCODE_TEXT:
            message = data.decode("utf-8", "replace") if isinstance(data, bytes) else data
            raise OpenpiServerError(message, self._await_close_code())
        if opcode == websocket.ABNF.OPCODE_CLOSE:
            code = _close_code(data)
            self._ws.shutdown()
            raise OpenpiServerError(f"the server closed the connection (code {code})", code)
        raise OpenpiServerError(f"unexpected WebSocket opcode {opcode}")

    def _await_close_code(self):
        """After an error text: the code of the close frame the server sends next, or None."""
        try:
            while True:
                opcode, data = self._ws.recv_data(control_frame=True)
                if opcode == websocket.ABNF.OPCODE_CLOSE:
                    return _close_code(data)
                # pings are answered by websocket-client itself; anything else is skipped
        except (websocket.WebSocketException, OSError):
            return None
        finally:
            self._ws.shutdown()


def _close_code(payload):
    """A close frame's payload starts with the code, 2 bytes big-endian; it may be empty."""
    return int.from_bytes(payload[:2], "big") if payload and len(payload) >= 2 else None


def healthz(host, port, timeout=10.0):
    """GET /healthz over plain HTTP -> (status code, body as text)."""
    connection = http.client.HTTPConnection(host, port, timeout=timeout)
    try:
        connection.request("GET", "/healthz")
        response = connection.getresponse()
        return response.status, response.read().decode("utf-8", "replace")
    finally:
        connection.close()
