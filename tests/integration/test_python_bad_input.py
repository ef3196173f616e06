"""The bad-input matrix through the Python client's generated stubs, against the real seam-server.

Run by CTest (it sets SEAM_SERVER_BINARY and SEAM_TEST_DATA_DIR): starts the server on a free
loopback port with the tiny bundle, stops it with SIGTERM at the end and expects a clean exit.
Each case builds a valid request with seam_client.build_infer_request, corrupts one field on
the wire message (going around the client's own checks), and expects the code the contract
(proto/seam/v1/policy.proto) promises, details() naming the field, and then the same valid
request answered with the same actions as before: the server stayed up and nothing stuck.
The C++ matrix is tests/integration/bad_input_matrix_test.cc.
"""
import math
import struct
import sys
import tempfile
import zlib
from pathlib import Path

import grpc
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "client" / "python"))
import seam_client  # noqa: E402
from seam_server_process import running_server  # noqa: E402

HORIZON, REAL_DIMS, ACTION_DIM, STATE_DIM = 50, 7, 32, 8
SERVER_MAX_MESSAGE = 16 << 20  # seam-server's default --max-message-mb


@pytest.fixture(scope="module")
def server():
    with running_server(startup_timeout_s=60) as target:
        yield target


class Env:
    """The stubs, a raw PolicyService stub that may send more than the server accepts, and the
    valid request with its reference answer."""

    def __init__(self, target):
        self.stubs = seam_client.load_stubs(Path(tempfile.mkdtemp()) / "stubs")
        self.pb2 = self.stubs.policy_pb2
        self.channel = grpc.insecure_channel(target, options=[
            ("grpc.max_send_message_length", 4 * SERVER_MAX_MESSAGE),
            ("grpc.max_receive_message_length", SERVER_MAX_MESSAGE)])
        self.stub = self.stubs.policy_pb2_grpc.PolicyServiceStub(self.channel)
        meta = self.stub.GetMetadata(self.pb2.GetMetadataRequest(), timeout=30)
        assert (meta.horizon, meta.real_action_dim, meta.action_dim, meta.state_dim) == \
            (HORIZON, REAL_DIMS, ACTION_DIM, STATE_DIM)
        self.observation = seam_client.random_observation(meta, np.random.default_rng(7))
        self.reference = self.stub.Infer(self.valid(), timeout=30)

    def valid(self):
        return seam_client.build_infer_request(self.pb2, method="seam", seed=9, **self.observation)

    def live_session(self):
        """(session id, its last chunk id) of a fresh session that has had one chunk."""
        started = self.stub.StartSession(self.pb2.StartSessionRequest(), timeout=30)
        first = seam_client.build_infer_request(self.pb2, method="seam", seed=3,
                                                session=(started.session_id, 0, 0), **self.observation)
        return started.session_id, self.stub.Infer(first, timeout=30).chunk_id


@pytest.fixture(scope="module")
def env(server):
    e = Env(server)
    yield e
    e.channel.close()


# --------------------------------------------------------------------------- wire helpers


def tensor(pb2, dtype, shape, data=None):
    """A seam.v1.Tensor with `data` (zeros of the right length by default)."""
    sizes = {pb2.DATA_TYPE_UINT8: 1, pb2.DATA_TYPE_FLOAT32: 4, pb2.DATA_TYPE_FLOAT64: 8, pb2.DATA_TYPE_INT64: 8}
    if data is None:
        data = bytes(int(np.prod(shape, dtype=np.int64)) * sizes.get(dtype, 1))
    return pb2.Tensor(dtype=dtype, shape=list(shape), data=data)


def floats(values, dtype="<f4"):
    return np.asarray(values, dtype=dtype).tobytes()


def with_value(count, index, value):
    out = np.zeros(count, dtype="<f4")
    out[index] = value
    return out.tobytes()


def png(width, height, payload=None):
    """A PNG file: 8-bit RGB, IHDR declaring width x height, one IDAT with `payload` (by default
    the zlib-compressed filtered scanlines of a gray image of that size)."""
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)
    if payload is None:
        payload = zlib.compress((b"\x00" + b"\x80" * (3 * width)) * height)
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", payload) + chunk(b"IEND", b"")


def image0(r):
    return r.observation.images[0]


def set_encoded(r, data):
    image0(r).ClearField("pixels")
    image0(r).encoded = data


def set_tail(r, pb2, dtype, shape, data=None):
    r.previous_tail.CopyFrom(tensor(pb2, dtype, shape, data))


def set_noise(r, pb2, dtype, shape, data=None):
    r.initial_noise.CopyFrom(tensor(pb2, dtype, shape, data))


def set_session(r, session_id, chunk_id=0, executed=0):
    r.session.session_id = session_id
    r.session.chunk_id = chunk_id
    r.session.executed_actions = executed


def in_live_session(chunk_offset=0, executed=0, end_first=False):
    def edit(r, env):
        session_id, chunk_id = env.live_session()
        if end_first:
            env.stub.EndSession(env.pb2.EndSessionRequest(session_id=session_id), timeout=30)
        set_session(r, session_id, chunk_id + chunk_offset, executed)
    return edit


# --------------------------------------------------------------------------- the matrix

INVALID = grpc.StatusCode.INVALID_ARGUMENT

# (name, edit(request, env), expected code, text details() must contain)
CASES = [
    # observation, prompt
    ("no_observation", lambda r, e: r.ClearField("observation"), INVALID, "observation"),
    ("prompt_over_token_budget", lambda r, e: setattr(r.observation, "prompt", "a" * 200), INVALID,
     "observation.prompt"),
    ("prompt_over_byte_limit", lambda r, e: setattr(r.observation, "prompt", "a" * 9000), INVALID,
     "observation.prompt"),
    # state
    ("state_missing", lambda r, e: r.observation.ClearField("state"), INVALID, "observation.state"),
    ("state_int64", lambda r, e: r.observation.state.CopyFrom(tensor(e.pb2, e.pb2.DATA_TYPE_INT64, [STATE_DIM])),
     INVALID, "observation.state"),
    ("state_no_dtype", lambda r, e: setattr(r.observation.state, "dtype", e.pb2.DATA_TYPE_UNSPECIFIED), INVALID,
     "observation.state"),
    ("state_no_shape", lambda r, e: r.observation.state.ClearField("shape"), INVALID, "observation.state"),
    ("state_wrong_length", lambda r, e: r.observation.state.CopyFrom(
        tensor(e.pb2, e.pb2.DATA_TYPE_FLOAT32, [STATE_DIM - 1])), INVALID, "observation.state"),
    ("state_short_bytes", lambda r, e: setattr(r.observation.state, "data", r.observation.state.data[:-1]),
     INVALID, "observation.state"),
    ("state_nan", lambda r, e: setattr(r.observation.state, "data", with_value(STATE_DIM, 0, math.nan)), INVALID,
     "observation.state"),
    ("state_inf", lambda r, e: setattr(r.observation.state, "data", with_value(STATE_DIM, 5, math.inf)), INVALID,
     "observation.state"),
    ("state_outside_float32", lambda r, e: r.observation.state.CopyFrom(
        tensor(e.pb2, e.pb2.DATA_TYPE_FLOAT64, [STATE_DIM], floats([1e300] * STATE_DIM, "<f8"))), INVALID,
     "observation.state[0]"),
    # images
    ("unknown_camera", lambda r, e: setattr(image0(r), "camera", "top"), INVALID, "observation.images[0].camera"),
    ("duplicate_camera", lambda r, e: r.observation.images.add().CopyFrom(image0(r)), INVALID,
     "observation.images[3].camera"),
    ("image_without_content", lambda r, e: image0(r).ClearField("pixels"), INVALID, "observation.images[0]"),
    ("pixels_two_channels", lambda r, e: image0(r).pixels.CopyFrom(
        tensor(e.pb2, e.pb2.DATA_TYPE_UINT8, [56, 56, 2])), INVALID, "observation.images[0].pixels"),
    ("pixels_float32", lambda r, e: image0(r).pixels.CopyFrom(tensor(e.pb2, e.pb2.DATA_TYPE_FLOAT32, [56, 56, 3])),
     INVALID, "observation.images[0].pixels"),
    ("pixels_rank_two", lambda r, e: image0(r).pixels.CopyFrom(tensor(e.pb2, e.pb2.DATA_TYPE_UINT8, [56, 168])),
     INVALID, "observation.images[0].pixels"),
    ("pixels_short_bytes", lambda r, e: setattr(image0(r).pixels, "data", image0(r).pixels.data[:-1]), INVALID,
     "observation.images[0].pixels"),
    ("image_empty", lambda r, e: image0(r).pixels.CopyFrom(tensor(e.pb2, e.pb2.DATA_TYPE_UINT8, [0, 56, 3])),
     INVALID, "observation.images[0].pixels"),
    ("image_huge_declared", lambda r, e: image0(r).pixels.CopyFrom(
        tensor(e.pb2, e.pb2.DATA_TYPE_UINT8, [100000, 100000, 3], b"\0\0\0")), INVALID,
     "observation.images[0].pixels"),
    ("image_over_side_limit", lambda r, e: image0(r).pixels.CopyFrom(
        tensor(e.pb2, e.pb2.DATA_TYPE_UINT8, [4097, 2, 3])), INVALID, "observation.images[0].pixels"),
    ("encoded_empty", lambda r, e: set_encoded(r, b""), INVALID, "observation.images[0].encoded"),
    ("jpeg_undecodable", lambda r, e: set_encoded(r, b"\xff\xd8\xff\xe0 not a jpeg"), INVALID,
     "observation.images[0].encoded"),
    ("png_truncated", lambda r, e: set_encoded(r, png(32, 24)[:40]), INVALID, "observation.images[0].encoded"),
    ("png_corrupt_data", lambda r, e: set_encoded(r, png(32, 24, payload=b"\x78\x9c garbage, not deflate")),
     INVALID, "observation.images[0].encoded"),
    ("png_declaring_huge_image", lambda r, e: set_encoded(r, png(100000, 100000, payload=zlib.compress(b"\0" * 16))),
     INVALID, "observation.images[0].encoded"),
    ("neither_jpeg_nor_png", lambda r, e: set_encoded(r, b"GIF89a\x01\x00\x01\x00"), INVALID,
     "observation.images[0].encoded"),
    # previous_tail
    ("tail_wrong_dims", lambda r, e: set_tail(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [10, REAL_DIMS - 1]), INVALID,
     "previous_tail"),
    ("tail_longer_than_horizon", lambda r, e: set_tail(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [HORIZON + 1, REAL_DIMS]),
     INVALID, "previous_tail"),
    ("tail_float64", lambda r, e: set_tail(r, e.pb2, e.pb2.DATA_TYPE_FLOAT64, [10, REAL_DIMS]), INVALID,
     "previous_tail"),
    ("tail_rank_one", lambda r, e: set_tail(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [10 * REAL_DIMS]), INVALID,
     "previous_tail"),
    ("tail_no_rows", lambda r, e: set_tail(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [0, REAL_DIMS]), INVALID,
     "previous_tail"),
    ("tail_extra_bytes", lambda r, e: set_tail(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [10, REAL_DIMS],
                                               bytes(10 * REAL_DIMS * 4 + 4)), INVALID, "previous_tail"),
    ("tail_inf", lambda r, e: set_tail(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [10, REAL_DIMS],
                                       with_value(10 * REAL_DIMS, 12, -math.inf)), INVALID, "previous_tail"),
    ("tail_nan", lambda r, e: set_tail(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [10, REAL_DIMS],
                                       with_value(10 * REAL_DIMS, 0, math.nan)), INVALID, "previous_tail"),
    # initial_noise
    ("noise_wrong_shape", lambda r, e: set_noise(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [2, 5]), INVALID,
     "initial_noise"),
    ("noise_float64", lambda r, e: set_noise(r, e.pb2, e.pb2.DATA_TYPE_FLOAT64, [HORIZON, ACTION_DIM]), INVALID,
     "initial_noise"),
    ("noise_nan", lambda r, e: set_noise(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [HORIZON, ACTION_DIM],
                                         with_value(HORIZON * ACTION_DIM, 100, math.nan)), INVALID, "initial_noise"),
    ("noise_inf", lambda r, e: set_noise(r, e.pb2, e.pb2.DATA_TYPE_FLOAT32, [HORIZON, ACTION_DIM],
                                         with_value(HORIZON * ACTION_DIM, 3, math.inf)), INVALID, "initial_noise"),
    # guidance
    ("method_unknown", lambda r, e: setattr(r.guidance, "method", 42), INVALID, "guidance.method"),
    ("lambda_too_big", lambda r, e: setattr(r.guidance, "lambda", 2.0), INVALID, "guidance.lambda"),
    ("lambda_negative", lambda r, e: setattr(r.guidance, "lambda", -0.01), INVALID, "guidance.lambda"),
    ("lambda_nan", lambda r, e: setattr(r.guidance, "lambda", math.nan), INVALID, "guidance.lambda"),
    ("window_zero", lambda r, e: setattr(r.guidance, "window", 0), INVALID, "guidance.window"),
    ("window_past_horizon", lambda r, e: setattr(r.guidance, "window", HORIZON + 1), INVALID, "guidance.window"),
    ("dims_unknown_group", lambda r, e: setattr(r.guidance, "dims", "elbow"), INVALID, "guidance.dims"),
    ("dims_index_out_of_range", lambda r, e: setattr(r.guidance, "dims", "0,7"), INVALID, "guidance.dims"),
    ("dims_listed_twice", lambda r, e: setattr(r.guidance, "dims", "1,1"), INVALID, "guidance.dims"),
    ("beta_zero", lambda r, e: setattr(r.guidance, "beta", 0.0), INVALID, "guidance.beta"),
    ("beta_inf", lambda r, e: setattr(r.guidance, "beta", math.inf), INVALID, "guidance.beta"),
    ("candidates_zero", lambda r, e: setattr(r.guidance, "num_candidates", 0), INVALID, "guidance.num_candidates"),
    ("candidates_too_many", lambda r, e: setattr(r.guidance, "num_candidates", 65), INVALID,
     "guidance.num_candidates"),
    ("schedule_unknown", lambda r, e: setattr(r.guidance, "schedule", "cosine"), INVALID, "guidance.schedule"),
    # N, d
    ("steps_zero", lambda r, e: setattr(r, "num_steps", 0), INVALID, "num_steps"),
    ("steps_too_many", lambda r, e: setattr(r, "num_steps", 100000), INVALID, "num_steps"),
    ("inference_delay_negative", lambda r, e: setattr(r, "inference_delay", -1), INVALID, "inference_delay"),
    ("inference_delay_past_horizon", lambda r, e: setattr(r, "inference_delay", HORIZON + 1), INVALID,
     "inference_delay"),
    # sessions
    ("session_executed_negative", lambda r, e: set_session(r, "x", 0, -1), INVALID, "session.executed_actions"),
    ("session_executed_past_horizon", lambda r, e: set_session(r, "x", 0, HORIZON + 1), INVALID,
     "session.executed_actions"),
    ("session_id_empty", lambda r, e: set_session(r, "", 0, 3), INVALID, "session.session_id"),
    ("session_unknown", lambda r, e: set_session(r, "no-such-robot"), grpc.StatusCode.NOT_FOUND,
     "session 'no-such-robot' is unknown"),
    ("session_ended", in_live_session(end_first=True), grpc.StatusCode.NOT_FOUND, "is unknown"),
    ("session_stale_chunk", in_live_session(chunk_offset=1000, executed=5), grpc.StatusCode.FAILED_PRECONDITION,
     "session.chunk_id"),
    # size: over the server's receive limit, refused by gRPC before the message is parsed
    ("message_oversized", lambda r, e: set_encoded(r, b"x" * (SERVER_MAX_MESSAGE + (1 << 20))),
     grpc.StatusCode.RESOURCE_EXHAUSTED, "larger than max"),
]


def test_the_matrix_is_at_least_thirty_cases():
    assert len(CASES) >= 30
    assert len({name for name, *_ in CASES}) == len(CASES)


@pytest.mark.parametrize("name,edit,code,field", CASES, ids=[c[0] for c in CASES])
def test_refused_with_the_contract_code_naming_the_field(env, name, edit, code, field):
    request = env.valid()
    edit(request, env)
    with pytest.raises(grpc.RpcError) as error:
        env.stub.Infer(request, timeout=30)
    assert error.value.code() == code, error.value.details()
    assert field in error.value.details()
    # The server stayed up and nothing of the bad request stuck: same request, same chunk.
    again = env.stub.Infer(env.valid(), timeout=30)
    assert again.actions.data == env.reference.actions.data
    assert list(again.actions.shape) == [HORIZON, REAL_DIMS]


def test_overlong_session_id_is_refused_at_start(env):
    with pytest.raises(grpc.RpcError) as error:
        env.stub.StartSession(env.pb2.StartSessionRequest(session_id="r" * 129), timeout=30)
    assert error.value.code() == grpc.StatusCode.INVALID_ARGUMENT
    assert "session_id" in error.value.details()
