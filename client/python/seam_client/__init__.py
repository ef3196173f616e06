"""SEAM Server example client in Python.

Generates the seam.v1 (and grpc.health.v1) Python stubs at run time from the .proto files in
the package (seam_client/protos: links to the repository's proto/ in a checkout, copies in
an installed wheel) into a cache directory, so no generated code is committed, and offers a
small PolicyClient:

    client = PolicyClient("localhost:50051")
    meta = client.metadata()
    result = client.infer(prompt="pick up the cube",
                          images={"base_0_rgb": rgb_uint8_hwc},   # or PNG/JPEG bytes
                          state=np.zeros(meta.state_dim, np.float32),
                          method="seam", seed=0, previous_tail=tail)
    result.actions        # np.float32 [H, real_action_dim], robot units
    result.response       # the seam.v1.InferResponse (timing, guidance report, chunk id)

Every call carries a deadline (default 10 s). The channel uses round_robin with client-side
health checking. Only UNAVAILABLE is retried (50 ms, x2, up to 1 s, within the deadline),
and only where a repeat is safe, the rule of the C++ client (client/client_lib/retry_policy.h):
GetMetadata, StartSession and EndSession by gRPC's retry policy, and Infer by PolicyClient
itself when the request carries explicit noise (a seed or initial_noise). An unseeded Infer
may have run before the error, and a repeat would be a new draw, so it is not sent again.

Demo: PYTHONPATH=client/python /usr/bin/python3 -m seam_client --target HOST:PORT
Install: client/python/pyproject.toml (docs/serving.md#clients).

Stub generation uses Debian's protoc + grpc_python_plugin (protobuf-compiler,
protobuf-compiler-grpc). grpc_tools.protoc is tried as a fallback: Debian's python3-grpc-tools
(1.14) predates proto3 `optional`, which policy.proto uses, so it works only where a newer
grpc_tools is installed. Only /usr/bin/python3 with Debian's python3-grpcio and
python3-numpy is needed otherwise.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Mapping, Optional, Sequence, Union

import numpy as np

# The package's own copies: in a checkout they are symbolic links to proto/seam/v1 (the
# contract) and client/client_lib/proto, so there is one source of truth; a wheel holds
# the files themselves.
PROTO_DIR = Path(__file__).resolve().parent / "protos"
POLICY_PROTO = PROTO_DIR / "seam" / "v1" / "policy.proto"
HEALTH_PROTO = PROTO_DIR / "grpc" / "health" / "v1" / "health.proto"

# Where each .proto goes in the staging tree, which fixes the Python module names. The health
# proto keeps its package (grpc.health.v1, so the service path is the standard one) but not
# its directory: a module named grpc.health.v1 would be shadowed by grpcio's `grpc` package.
_STAGED = {"seam/v1/policy.proto": POLICY_PROTO, "seam_health/v1/health.proto": HEALTH_PROTO}

DEFAULT_DEADLINE_S = 10.0
DEFAULT_MAX_MESSAGE_BYTES = 16 * 1024 * 1024

_DTYPES = {
    # seam.v1.DataType value -> numpy dtype (little-endian, as the wire is)
    1: np.dtype("u1"),
    2: np.dtype("<f4"),
    3: np.dtype("<f8"),
    4: np.dtype("<i8"),
}
_DTYPE_CODES = {(d.kind, d.itemsize): code for code, d in _DTYPES.items()}

METHODS = {"default": 0, "baseline": 1, "seam": 2, "seam-paper": 6}


# --------------------------------------------------------------------------- stubs


def _cache_key() -> str:
    import google.protobuf

    digest = hashlib.sha256()
    for staged, source in sorted(_STAGED.items()):
        digest.update(staged.encode())
        digest.update(source.read_bytes())
    # Generated code must match the protobuf runtime that imports it.
    digest.update(google.protobuf.__version__.encode())
    return digest.hexdigest()[:16]


def default_cache_dir() -> Path:
    """$SEAM_STUB_DIR, else ~/.cache/seam/python-stubs (a temp dir if that is not writable)."""
    if os.environ.get("SEAM_STUB_DIR"):
        return Path(os.environ["SEAM_STUB_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "seam" / "python-stubs"
    try:
        base.mkdir(parents=True, exist_ok=True)
        if os.access(base, os.W_OK):
            return base
    except OSError:
        pass
    return Path(tempfile.gettempdir()) / f"seam-python-stubs-{os.getuid()}"


def _generators(source_dir: Path, out_dir: Path) -> list:
    """The protoc invocations to try, best first: (name, argv)."""
    files = list(_STAGED)
    out = []
    protoc = shutil.which("protoc")
    plugin = shutil.which("grpc_python_plugin")
    if protoc and plugin:
        out.append(("protoc + grpc_python_plugin", [
            protoc, f"-I{source_dir}", f"--python_out={out_dir}", f"--grpc_python_out={out_dir}",
            f"--plugin=protoc-gen-grpc_python={plugin}", *files]))
    out.append(("grpc_tools.protoc", [
        sys.executable, "-m", "grpc_tools.protoc", f"-I{source_dir}",
        f"--python_out={out_dir}", f"--grpc_python_out={out_dir}", *files]))
    return out


def generate_stubs(out_dir: Path) -> str:
    """Generates the stubs into out_dir (which must exist and be empty); returns the generator used."""
    errors = []
    with tempfile.TemporaryDirectory(prefix="seam-proto-src-") as staging:
        source_dir = Path(staging)
        for staged, source in _STAGED.items():
            target = source_dir / staged
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
        for name, argv in _generators(source_dir, out_dir):
            try:
                run = subprocess.run(argv, capture_output=True, text=True, timeout=120)
            except (OSError, subprocess.TimeoutExpired) as e:
                errors.append(f"{name}: {e}")
                continue
            if run.returncode == 0 and (out_dir / "seam" / "v1" / "policy_pb2_grpc.py").exists():
                return name
            errors.append(f"{name}: exit {run.returncode}: {run.stderr.strip()}")
            for child in out_dir.iterdir():  # leave nothing half-written for the next try
                if child.is_dir():
                    shutil.rmtree(child)
                else:
                    child.unlink()
    raise RuntimeError(
        "could not generate the seam.v1 Python stubs; install Debian's protobuf-compiler and "
        "protobuf-compiler-grpc (protoc, grpc_python_plugin).\n  " + "\n  ".join(errors))


def ensure_stubs(cache_dir: Optional[Path] = None) -> Path:
    """The directory holding generated stubs for the current protos, generating them if needed.

    Safe against concurrent callers: stubs are generated into a private directory that is
    renamed into place; a loser of the race discards its copy.
    """
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    final = cache_dir / _cache_key()
    if (final / "seam" / "v1" / "policy_pb2_grpc.py").exists():
        return final
    cache_dir.mkdir(parents=True, exist_ok=True)
    building = Path(tempfile.mkdtemp(prefix=".building-", dir=cache_dir))
    try:
        generate_stubs(building)
        try:
            os.rename(building, final)
        except OSError:
            if not (final / "seam" / "v1" / "policy_pb2_grpc.py").exists():
                raise
    finally:
        if building.exists():
            shutil.rmtree(building, ignore_errors=True)
    return final


def load_stubs(cache_dir: Optional[Path] = None) -> types.SimpleNamespace:
    """Imports the generated modules: .policy_pb2, .policy_pb2_grpc, .health_pb2, .health_pb2_grpc."""
    stub_dir = str(ensure_stubs(cache_dir))
    if stub_dir not in sys.path:
        sys.path.insert(0, stub_dir)
    return types.SimpleNamespace(
        directory=stub_dir,
        policy_pb2=importlib.import_module("seam.v1.policy_pb2"),
        policy_pb2_grpc=importlib.import_module("seam.v1.policy_pb2_grpc"),
        health_pb2=importlib.import_module("seam_health.v1.health_pb2"),
        health_pb2_grpc=importlib.import_module("seam_health.v1.health_pb2_grpc"),
    )


# --------------------------------------------------------------------------- tensors


def make_tensor(pb2, array, dtype, field: str):
    """A seam.v1.Tensor of `array` converted to `dtype` (one of the wire dtypes)."""
    dtype = np.dtype(dtype)
    code = _DTYPE_CODES.get((dtype.kind, dtype.itemsize))
    if code is None:
        raise ValueError(f"{field}: dtype {dtype} is not a seam.v1 tensor dtype")
    data = np.ascontiguousarray(np.asarray(array), dtype=_DTYPES[code])
    if dtype.kind == "f" and not np.all(np.isfinite(data)):
        raise ValueError(f"{field}: contains NaN or infinity")
    return pb2.Tensor(dtype=code, shape=list(data.shape), data=data.tobytes())


def tensor_to_numpy(tensor, field: str) -> np.ndarray:
    """The tensor's values with its shape; ValueError naming `field` when it is malformed."""
    if tensor.dtype not in _DTYPES:
        raise ValueError(f"{field}: dtype {tensor.dtype} is not a tensor dtype")
    dtype = _DTYPES[tensor.dtype]
    shape = tuple(tensor.shape)
    if any(d < 0 for d in shape):
        raise ValueError(f"{field}: shape {list(shape)} has a negative dim")
    expected = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if len(tensor.data) != expected:
        raise ValueError(f"{field}: data has {len(tensor.data)} bytes but shape {list(shape)} "
                         f"of {dtype} needs {expected}")
    return np.frombuffer(tensor.data, dtype=dtype).reshape(shape).copy()


ImageInput = Union[np.ndarray, bytes]


def build_infer_request(pb2, *, prompt: str = "", images: Optional[Mapping[str, ImageInput]] = None,
                        state=None, method: str = "default", seed: Optional[int] = None,
                        previous_tail=None, session=None, num_steps: Optional[int] = None,
                        lam: Optional[float] = None, window: Optional[int] = None,
                        dims: str = "", request_id: str = "", seam_schedules: Optional[Mapping] = None):
    """A seam.v1.InferRequest from numpy inputs.

    images: camera name -> uint8 [H, W, 3] RGB array (sent as pixels) or PNG/JPEG bytes (sent
    as encoded). state: [state_dim] (float32 or float64 keeps its width; other types become
    float32). previous_tail: [L, real_action_dim], robot units. session: (session_id,
    chunk_id, executed_actions) instead of a tail. method "seam-paper" is SEAM at the seed
    paper's setting whatever the server's defaults. seam_schedules: SEAM's schedules beyond the
    paper as GuidanceParams fields (window_start, row_profile, taper, schedule, late_steps,
    gate); those left out take the server's defaults.
    """
    if method not in METHODS:
        raise ValueError(f"method: {method!r} is not one of {sorted(METHODS)}")
    if previous_tail is not None and session is not None:
        raise ValueError("previous_tail and session are exclusive (the request's `prior` oneof)")
    request = pb2.InferRequest(request_id=request_id)
    obs = request.observation
    obs.prompt = prompt
    for camera, image in (images or {}).items():
        field = f"observation.images[{camera!r}]"
        entry = obs.images.add(camera=camera)
        if isinstance(image, (bytes, bytearray)):
            entry.encoded = bytes(image)
            continue
        array = np.asarray(image)
        if array.ndim != 3 or array.shape[2] != 3 or array.dtype != np.uint8:
            raise ValueError(f"{field}: expected uint8 [height, width, 3] RGB, got "
                             f"{array.dtype} {list(array.shape)}")
        entry.pixels.CopyFrom(make_tensor(pb2, array, np.uint8, field))
    if state is not None:
        state = np.asarray(state)
        if state.ndim != 1:
            raise ValueError(f"observation.state: expected [state_dim], got {list(state.shape)}")
        width = np.float64 if state.dtype == np.float64 else np.float32
        obs.state.CopyFrom(make_tensor(pb2, state, width, "observation.state"))
    if previous_tail is not None:
        tail = np.asarray(previous_tail)
        if tail.ndim != 2 or tail.shape[0] < 1:
            raise ValueError(f"previous_tail: expected [L >= 1, dims], got {list(tail.shape)}")
        request.previous_tail.CopyFrom(make_tensor(pb2, tail, np.float32, "previous_tail"))
    if session is not None:
        session_id, chunk_id, executed = session
        request.session.session_id = session_id
        request.session.chunk_id = chunk_id
        request.session.executed_actions = executed
    request.guidance.method = METHODS[method]
    if lam is not None:
        setattr(request.guidance, "lambda", lam)  # `lambda` is a Python keyword
    if window is not None:
        request.guidance.window = window
    request.guidance.dims = dims
    allowed = ("window_start", "row_profile", "taper", "schedule", "late_steps", "gate")
    for name, value in (seam_schedules or {}).items():
        if name not in allowed:
            raise ValueError(f"seam_schedules: {name!r} is not one of {list(allowed)}")
        setattr(request.guidance, name, value)
    if seed is not None:
        request.seed = seed
    if num_steps is not None:
        request.num_steps = num_steps
    return request


# --------------------------------------------------------------------------- client


# The calls that are always safe to repeat (client/client_lib/retry_policy.h): GetMetadata is
# read-only, and a repeated StartSession / EndSession is fenced by the server's session table.
# Infer is not listed: an Infer without explicit noise may have run before its UNAVAILABLE,
# and a repeat would be a new draw. PolicyClient retries seeded Infer calls itself.
RETRIED_METHODS = ("GetMetadata", "StartSession", "EndSession")
INITIAL_BACKOFF_S = 0.05
MAX_BACKOFF_S = 1.0


def is_idempotent_infer(request) -> bool:
    """True when the InferRequest carries explicit noise (a seed, 0 included, or initial_noise):
    then every replica answers a repeat with the chunk the lost attempt would have returned."""
    return request.WhichOneof("noise") is not None


def service_config(health_checking: bool = True, max_retries: int = 3) -> str:
    """round_robin, optional client-side health checking, and retries on UNAVAILABLE only, for
    the methods in RETRIED_METHODS (Infer is retried by PolicyClient, and only when seeded)."""
    config = {"loadBalancingConfig": [{"round_robin": {}}]}
    # gRPC refuses a retryPolicy with maxAttempts < 2 (the channel fails to build), so
    # max_retries=0 means no methodConfig at all: no retries.
    if max_retries > 0:
        config["methodConfig"] = [{
            "name": [{"service": "seam.v1.PolicyService", "method": m} for m in RETRIED_METHODS],
            "retryPolicy": {
                "maxAttempts": max_retries + 1,  # gRPC caps this at 5
                "initialBackoff": f"{INITIAL_BACKOFF_S:g}s",
                "maxBackoff": f"{MAX_BACKOFF_S:g}s",
                "backoffMultiplier": 2,
                "retryableStatusCodes": ["UNAVAILABLE"],
            },
        }]
    if health_checking:
        config["healthCheckConfig"] = {"serviceName": ""}
    return json.dumps(config)


@dataclass
class InferResult:
    actions: np.ndarray      # float32 [H, real_action_dim], robot units
    response: object         # seam.v1.InferResponse
    round_trip_ms: float     # measured by the client


class PolicyClient:
    """A seam.v1.PolicyService client. Every call has a deadline; thread-safe like a gRPC stub."""

    def __init__(self, target: str, deadline_s: float = DEFAULT_DEADLINE_S,
                 max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES, health_checking: bool = True,
                 max_retries: int = 3, stubs: Optional[types.SimpleNamespace] = None):
        import grpc

        if deadline_s <= 0:
            raise ValueError(f"deadline_s must be positive, got {deadline_s}")
        self._grpc = grpc
        self.stubs = stubs or load_stubs()
        self.target = target
        self.deadline_s = deadline_s
        self.max_retries = max_retries
        base = [("grpc.max_receive_message_length", max_message_bytes),
                ("grpc.max_send_message_length", max_message_bytes)]
        # gRPC only retries a call whose request fits its retry buffer (256 KiB by default,
        # less than one observation with images), so size the buffer to the message limit.
        options = base + [("grpc.service_config", service_config(health_checking, max_retries)),
                          ("grpc.per_rpc_retry_buffer_size", max_message_bytes)]
        self._channel = grpc.insecure_channel(target, options=options)
        self._stub = self.stubs.policy_pb2_grpc.PolicyServiceStub(self._channel)
        # Health probes go around client-side health checking, which would hide NOT_SERVING.
        self._probe = grpc.insecure_channel(target, options=base + [("grpc.inhibit_health_checking", 1)])
        self._health = self.stubs.health_pb2_grpc.HealthStub(self._probe)

    def close(self) -> None:
        self._channel.close()
        self._probe.close()

    def __enter__(self) -> "PolicyClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _timeout(self, deadline_s: Optional[float]) -> float:
        return self.deadline_s if deadline_s is None else deadline_s

    def metadata(self, deadline_s: Optional[float] = None):
        return self._stub.GetMetadata(self.stubs.policy_pb2.GetMetadataRequest(),
                                      timeout=self._timeout(deadline_s))

    def health(self, service: str = "", deadline_s: Optional[float] = None) -> str:
        """'SERVING', 'NOT_SERVING', ...; raises grpc.RpcError when the server cannot be reached."""
        pb2 = self.stubs.health_pb2
        response = self._health.Check(pb2.HealthCheckRequest(service=service),
                                      timeout=self._timeout(deadline_s))
        return pb2.HealthCheckResponse.ServingStatus.Name(response.status)

    def _infer_with_retries(self, request, timeout: float):
        """One Infer; a seeded one (is_idempotent_infer) is sent again on UNAVAILABLE, up to
        max_retries times with exponential backoff, all within the one deadline."""
        attempts = 1 + (self.max_retries if is_idempotent_infer(request) else 0)
        end = time.monotonic() + timeout
        backoff = INITIAL_BACKOFF_S
        for attempt in range(attempts):
            try:
                return self._stub.Infer(request, timeout=max(0.0, end - time.monotonic()))
            except self._grpc.RpcError as err:
                last = attempt + 1 == attempts
                if last or err.code() != self._grpc.StatusCode.UNAVAILABLE or time.monotonic() + backoff >= end:
                    raise
            time.sleep(backoff)
            backoff = min(MAX_BACKOFF_S, backoff * 2)
        raise AssertionError("unreachable")

    def infer_request(self, request, deadline_s: Optional[float] = None) -> InferResult:
        start = time.perf_counter()
        response = self._infer_with_retries(request, self._timeout(deadline_s))
        round_trip_ms = (time.perf_counter() - start) * 1e3
        actions = tensor_to_numpy(response.actions, "InferResponse.actions")
        if actions.ndim != 2:
            raise ValueError(f"InferResponse.actions: expected [H, dims], got {list(actions.shape)}")
        return InferResult(actions=actions.astype(np.float32, copy=False), response=response,
                           round_trip_ms=round_trip_ms)

    def infer(self, deadline_s: Optional[float] = None, **request_fields) -> InferResult:
        """build_infer_request(**request_fields), sent with a deadline."""
        request = build_infer_request(self.stubs.policy_pb2, **request_fields)
        return self.infer_request(request, deadline_s)

    def start_session(self, session_id: str = "", deadline_s: Optional[float] = None) -> str:
        pb2 = self.stubs.policy_pb2
        return self._stub.StartSession(pb2.StartSessionRequest(session_id=session_id),
                                       timeout=self._timeout(deadline_s)).session_id

    def end_session(self, session_id: str, deadline_s: Optional[float] = None) -> None:
        pb2 = self.stubs.policy_pb2
        self._stub.EndSession(pb2.EndSessionRequest(session_id=session_id),
                              timeout=self._timeout(deadline_s))


# --------------------------------------------------------------------------- demo


def timing_line(result: InferResult) -> str:
    t = result.response.timing
    ms = lambda us: f"{us / 1e3:8.2f}"  # noqa: E731
    return (f"queue {ms(t.queue_us)}  preprocess {ms(t.preprocess_us)}  prefix {ms(t.prefix_us)}"
            f"  denoise {ms(t.denoise_us)}  (guidance {ms(t.guidance_us)})  server {ms(t.total_us)}"
            f"  client {result.round_trip_ms:8.2f}  ms")


# What the example sends when the model lists no example prompts: short, because the
# model's tokenizer and its max_tokens budget are the server's business.
FALLBACK_PROMPT = "do the task"


def default_prompt(meta) -> str:
    """The model's first example prompt (ModelMetadata.example_prompts), else FALLBACK_PROMPT."""
    for prompt in getattr(meta, "example_prompts", ()):
        if prompt:
            return prompt
    return FALLBACK_PROMPT


def random_observation(meta, rng: np.random.Generator, prompt: str = "") -> Dict[str, object]:
    """Random images per camera at the model's image size, a random state, and ``prompt``
    (default: default_prompt(meta), a prompt the model accepts)."""
    size = meta.image_size or 224
    return {
        "prompt": prompt or default_prompt(meta),
        "images": {camera: rng.integers(0, 256, (size, size, 3), dtype=np.uint8)
                   for camera in meta.cameras},
        "state": rng.standard_normal(meta.state_dim).astype(np.float32),
    }


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--target", required=True, help="HOST:PORT of a SEAM Server")
    parser.add_argument("--requests", type=int, default=3, help="Infer calls per method")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--deadline", type=float, default=DEFAULT_DEADLINE_S, help="seconds per call")
    parser.add_argument("--stub-dir", type=Path, default=None, help="where generated stubs are cached")
    parser.add_argument("--prompt", default="",
                        help="task prompt (default: the model's first example prompt from its metadata)")
    args = parser.parse_args(argv)

    import grpc
    from google.protobuf import json_format

    stubs = load_stubs(args.stub_dir)
    with PolicyClient(args.target, deadline_s=args.deadline, stubs=stubs) as client:
        try:
            print("health:", client.health())
            meta = client.metadata()
        except grpc.RpcError as e:
            print(f"error: {e.code().name}: {e.details()}", file=sys.stderr)
            return 3
        print(json.dumps(json_format.MessageToDict(meta, preserving_proto_field_name=True), indent=2))
        k = meta.default_execute_steps or 1
        rng = np.random.default_rng(args.seed)
        for method in ("baseline", "seam"):
            print(f"\n== {method}: {args.requests} chained chunks, executing K = {k} of each")
            tail = None
            for i in range(args.requests):
                try:
                    result = client.infer(method=method, seed=args.seed + i, previous_tail=tail,
                                          request_id=f"py-{method}-{i}",
                                          **random_observation(meta, rng, args.prompt))
                except grpc.RpcError as e:
                    print(f"error: {e.code().name}: {e.details()}", file=sys.stderr)
                    return 3
                g = result.response.guidance
                applied = {0: "default", 1: "baseline", 2: "seam"}.get(g.applied, str(g.applied))
                note = f" ({g.skipped_reason})" if g.skipped_reason else ""
                print(f"chunk {result.response.chunk_id:4d} {list(result.actions.shape)} "
                      f"applied {applied}{note}\n    {timing_line(result)}")
                tail = result.actions[k:] if k < result.actions.shape[0] else None
    return 0
