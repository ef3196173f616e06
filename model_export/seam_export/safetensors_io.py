"""Our own reader and writer of the safetensors format (no third-party safetensors package).

Format: an 8-byte little-endian unsigned header length N, N bytes of UTF-8 JSON
``{name: {"dtype": "F32"|"BF16"|..., "shape": [...], "data_offsets": [begin, end]},
"__metadata__": {str: str}}`` (metadata optional), then the raw little-endian tensor bytes.
Offsets are relative to the first byte after the header.

Contract
- ``SafetensorsFile(path)`` parses and checks the header at open time and memory-maps the
  file; ``get(name)`` returns one tensor as a fresh CPU torch tensor in the file's dtype
  (BF16 is read as uint16 bits reinterpreted as torch.bfloat16), so a reader holding a
  7 GB checkpoint needs the memory of one tensor at a time. ``names()`` lists tensors in
  file order (ascending offsets); ``info(name)`` gives dtype, shape and offsets without
  reading data. Use it as a context manager, or call ``close()``.
- Every malformed input raises ``SafetensorsError`` (a ValueError) whose message names the
  file and, where one is involved, the tensor: a file shorter than 8 bytes, a header
  length beyond the file or above ``MAX_HEADER_BYTES``, a header that is not UTF-8 JSON
  object, an entry without dtype / shape / data_offsets, an unknown dtype, a bad shape, an
  offset pair that is not two ints with 0 <= begin <= end, an end beyond the data area,
  a byte length != prod(shape)·itemsize, tensors that overlap, or bytes of the data area
  that no tensor covers (the format forbids holes), and a non-string metadata value.
- ``save_file(tensors, path, metadata=None)`` writes deterministically: names sorted,
  data laid out in that order with no gaps, JSON with no spaces and sorted keys, padded
  with trailing spaces so the data area starts on an 8-byte boundary. It writes through a
  temporary file and renames it into place. Tensors are written from CPU, contiguous.
- ``load_file(path)`` reads every tensor into a dict (convenient for small files).
- Supported dtypes: F64, F32, F16, BF16, I64, I32, I16, I8, U8, BOOL.
"""

import json
import math
import mmap
import os
import struct
import sys
from dataclasses import dataclass
from typing import Dict, Iterator, List, Mapping, Optional, Tuple

import numpy as np
import torch

HEADER_LENGTH_BYTES = 8
MAX_HEADER_BYTES = 100 * 2**20  # the reference implementation's limit
METADATA_KEY = "__metadata__"

# safetensors dtype -> (torch dtype, numpy dtype used to read the raw bytes, itemsize)
_DTYPES: Dict[str, Tuple[torch.dtype, np.dtype, int]] = {
    "F64": (torch.float64, np.dtype("<f8"), 8),
    "F32": (torch.float32, np.dtype("<f4"), 4),
    "F16": (torch.float16, np.dtype("<f2"), 2),
    "BF16": (torch.bfloat16, np.dtype("<i2"), 2),  # bits only: numpy has no bfloat16
    "I64": (torch.int64, np.dtype("<i8"), 8),
    "I32": (torch.int32, np.dtype("<i4"), 4),
    "I16": (torch.int16, np.dtype("<i2"), 2),
    "I8": (torch.int8, np.dtype("i1"), 1),
    "U8": (torch.uint8, np.dtype("u1"), 1),
    "BOOL": (torch.bool, np.dtype("?"), 1),
}
_NAME_OF_TORCH_DTYPE = {torch_dtype: name for name, (torch_dtype, _, _) in _DTYPES.items()}
DTYPE_NAMES = tuple(_DTYPES)

if sys.byteorder != "little":  # raw tensor bytes are written in host order below
    raise ImportError("safetensors_io assumes a little-endian host")


class SafetensorsError(ValueError):
    """A malformed safetensors file; the message names the file and the tensor."""


@dataclass(frozen=True)
class TensorInfo:
    name: str
    dtype: str
    shape: Tuple[int, ...]
    begin: int
    end: int

    @property
    def numel(self) -> int:
        return math.prod(self.shape)

    @property
    def torch_dtype(self) -> torch.dtype:
        return _DTYPES[self.dtype][0]


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _parse_entry(path: str, name: str, entry, data_len: int) -> TensorInfo:
    where = f"{path}: tensor {name!r}"
    if not isinstance(entry, dict):
        raise SafetensorsError(f"{where}: header entry must be an object")
    for field in ("dtype", "shape", "data_offsets"):
        if field not in entry:
            raise SafetensorsError(f"{where}: header entry has no {field!r}")
    dtype = entry["dtype"]
    if dtype not in _DTYPES:
        raise SafetensorsError(f"{where}: unknown dtype {dtype!r} (known: {', '.join(DTYPE_NAMES)})")
    shape = entry["shape"]
    if not isinstance(shape, list) or not all(_is_int(d) and d >= 0 for d in shape):
        raise SafetensorsError(f"{where}: shape must be a list of non-negative ints, got {shape!r}")
    offsets = entry["data_offsets"]
    if not (isinstance(offsets, list) and len(offsets) == 2 and all(_is_int(o) for o in offsets)):
        raise SafetensorsError(f"{where}: data_offsets must be two ints, got {offsets!r}")
    begin, end = offsets
    if begin < 0 or end < begin:
        raise SafetensorsError(f"{where}: data_offsets [{begin}, {end}] are out of order")
    if end > data_len:
        raise SafetensorsError(
            f"{where}: data_offsets [{begin}, {end}] lie outside the data area of {data_len} bytes"
            " (truncated file?)"
        )
    expected = math.prod(shape) * _DTYPES[dtype][2]
    if end - begin != expected:
        raise SafetensorsError(
            f"{where}: holds {end - begin} bytes but shape {shape} of {dtype} needs {expected}"
        )
    return TensorInfo(name, dtype, tuple(shape), begin, end)


class SafetensorsFile:
    """A checked, memory-mapped safetensors file; tensors are read one at a time."""

    def __init__(self, path: str):
        self.path = str(path)
        self._file = open(self.path, "rb")
        self._map: Optional[mmap.mmap] = None
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def _open(self) -> None:
        path = self.path
        file_size = os.fstat(self._file.fileno()).st_size
        if file_size < HEADER_LENGTH_BYTES:
            raise SafetensorsError(f"{path}: {file_size} bytes is too short for the 8-byte header length")
        (header_len,) = struct.unpack("<Q", self._file.read(HEADER_LENGTH_BYTES))
        if header_len > MAX_HEADER_BYTES:
            raise SafetensorsError(f"{path}: header length {header_len} exceeds the {MAX_HEADER_BYTES}-byte limit")
        if HEADER_LENGTH_BYTES + header_len > file_size:
            raise SafetensorsError(
                f"{path}: header length {header_len} is larger than the file "
                f"({file_size - HEADER_LENGTH_BYTES} bytes after the length field)"
            )
        raw = self._file.read(header_len)
        try:
            header = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise SafetensorsError(f"{path}: header is not valid UTF-8 JSON: {e}") from None
        if not isinstance(header, dict):
            raise SafetensorsError(f"{path}: header must be a JSON object")
        self.data_start = HEADER_LENGTH_BYTES + header_len
        self.data_len = file_size - self.data_start
        metadata = header.pop(METADATA_KEY, None) or {}
        if not isinstance(metadata, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()
        ):
            raise SafetensorsError(f"{path}: {METADATA_KEY} must map strings to strings")
        self.metadata: Dict[str, str] = dict(metadata)
        infos = [_parse_entry(path, name, entry, self.data_len) for name, entry in header.items()]
        infos.sort(key=lambda i: (i.begin, i.end, i.name))
        covered = 0
        previous: Optional[TensorInfo] = None
        for info in infos:
            if info.begin < covered:
                raise SafetensorsError(
                    f"{path}: tensor {info.name!r} at [{info.begin}, {info.end}] overlaps tensor "
                    f"{previous.name!r} at [{previous.begin}, {previous.end}]"
                )
            if info.begin > covered:
                raise SafetensorsError(
                    f"{path}: bytes [{covered}, {info.begin}) before tensor {info.name!r} belong to no tensor"
                )
            covered = info.end
            previous = info
        if covered != self.data_len:
            raise SafetensorsError(
                f"{path}: the data area has {self.data_len} bytes but the tensors cover {covered}"
            )
        self._infos: Dict[str, TensorInfo] = {i.name: i for i in infos}
        if self.data_len > 0:
            self._map = mmap.mmap(self._file.fileno(), 0, access=mmap.ACCESS_READ)

    # -- queries

    def names(self) -> List[str]:
        return list(self._infos)

    def __contains__(self, name: str) -> bool:
        return name in self._infos

    def __iter__(self) -> Iterator[str]:
        return iter(self._infos)

    def __len__(self) -> int:
        return len(self._infos)

    def info(self, name: str) -> TensorInfo:
        try:
            return self._infos[name]
        except KeyError:
            raise KeyError(f"{self.path}: no tensor {name!r}") from None

    def get(self, name: str) -> torch.Tensor:
        info = self.info(name)
        torch_dtype, np_dtype, _ = _DTYPES[info.dtype]
        if info.numel == 0:
            return torch.empty(info.shape, dtype=torch_dtype)
        assert self._map is not None
        flat = np.frombuffer(self._map, dtype=np_dtype, count=info.numel, offset=self.data_start + info.begin)
        tensor = torch.from_numpy(flat.copy())  # own the memory: the map is read-only
        if info.dtype == "BF16":
            tensor = tensor.view(torch.bfloat16)
        return tensor.reshape(info.shape)

    # -- lifetime

    def close(self) -> None:
        if self._map is not None:
            self._map.close()
            self._map = None
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> "SafetensorsFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def load_file(path: str) -> Dict[str, torch.Tensor]:
    with SafetensorsFile(path) as f:
        return {name: f.get(name) for name in f.names()}


def _tensor_bytes(name: str, tensor: torch.Tensor) -> bytes:
    t = tensor.detach().to("cpu").contiguous()
    if t.dtype == torch.bfloat16:
        t = t.view(torch.int16)
    return t.numpy().tobytes()


def save_file(
    tensors: Mapping[str, torch.Tensor], path: str, metadata: Optional[Mapping[str, str]] = None
) -> None:
    names = sorted(tensors)
    header: Dict[str, object] = {}
    offset = 0
    for name in names:
        if name == METADATA_KEY:
            raise SafetensorsError(f"{path}: {METADATA_KEY!r} cannot name a tensor")
        tensor = tensors[name]
        if tensor.dtype not in _NAME_OF_TORCH_DTYPE:
            raise SafetensorsError(f"{path}: tensor {name!r} has unsupported dtype {tensor.dtype}")
        nbytes = tensor.numel() * tensor.element_size()
        header[name] = {
            "dtype": _NAME_OF_TORCH_DTYPE[tensor.dtype],
            "shape": list(tensor.shape),
            "data_offsets": [offset, offset + nbytes],
        }
        offset += nbytes
    if metadata:
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()):
            raise SafetensorsError(f"{path}: metadata must map strings to strings")
        header[METADATA_KEY] = dict(metadata)
    text = json.dumps(header, separators=(",", ":"), sort_keys=True).encode("utf-8")
    text += b" " * (-(HEADER_LENGTH_BYTES + len(text)) % 8)
    tmp = f"{path}.tmp"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for name in names:
            f.write(_tensor_bytes(name, tensors[name]))
    os.replace(tmp, path)
