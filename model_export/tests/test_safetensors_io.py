"""safetensors_io: round trips, deterministic bytes, and a named error for every malformed file."""

import json
import os
import struct

import pytest
import torch

from seam_export.safetensors_io import SafetensorsError, SafetensorsFile, load_file, save_file


def _write_raw(path, header, data=b"", header_len=None):
    """A hand-made file: explicit header dict (or raw bytes), data bytes, optional fake length."""
    text = header if isinstance(header, bytes) else json.dumps(header).encode()
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(text) if header_len is None else header_len))
        f.write(text)
        f.write(data)
    return str(path)


def _f32_entry(shape, begin, end, dtype="F32"):
    return {"dtype": dtype, "shape": shape, "data_offsets": [begin, end]}


def test_round_trip_fp32_bf16_and_other_dtypes(tmp_path):
    g = torch.Generator().manual_seed(3)
    tensors = {
        "w.f32": torch.randn(4, 5, generator=g),
        "w.bf16": torch.randn(3, 7, generator=g).to(torch.bfloat16),
        "w.f16": torch.randn(6, generator=g).to(torch.float16),
        "w.f64": torch.randn(2, 2, generator=g, dtype=torch.float64),
        "ids": torch.arange(-5, 5, dtype=torch.int64),
        "flags": torch.tensor([True, False, True]),
        "bytes": torch.tensor([0, 255, 7], dtype=torch.uint8),
        "scalar": torch.tensor(2.5),
        "empty": torch.zeros(0, 3),
    }
    path = str(tmp_path / "m.safetensors")
    save_file(tensors, path, metadata={"format": "pt"})
    with SafetensorsFile(path) as f:
        assert sorted(f.names()) == sorted(tensors)
        assert f.metadata == {"format": "pt"}
        assert f.info("w.bf16").dtype == "BF16" and f.info("w.bf16").shape == (3, 7)
        for name, want in tensors.items():
            got = f.get(name)
            assert got.dtype == want.dtype and got.shape == want.shape, name
            assert torch.equal(got, want), name  # bit-exact, bf16 included
    bf16 = load_file(path)["w.bf16"]
    assert torch.equal(bf16.view(torch.int16), tensors["w.bf16"].view(torch.int16))


def test_writer_is_deterministic_and_aligned(tmp_path):
    a = {"b": torch.ones(3), "a": torch.zeros(2, 2, dtype=torch.bfloat16)}
    b = {"a": torch.zeros(2, 2, dtype=torch.bfloat16), "b": torch.ones(3)}
    pa, pb = str(tmp_path / "a.st"), str(tmp_path / "b.st")
    save_file(a, pa)
    save_file(b, pb)
    with open(pa, "rb") as fa, open(pb, "rb") as fb:
        raw = fa.read()
        assert raw == fb.read()
    (n,) = struct.unpack("<Q", raw[:8])
    assert (8 + n) % 8 == 0
    header = json.loads(raw[8 : 8 + n])
    assert list(header) == ["a", "b"]  # sorted names, data laid out in that order
    assert header["a"]["data_offsets"] == [0, 8] and header["b"]["data_offsets"] == [8, 20]
    assert len(raw) == 8 + n + 20


def test_reads_lazily_one_tensor_at_a_time(tmp_path):
    path = str(tmp_path / "m.st")
    save_file({"x": torch.arange(6, dtype=torch.float32), "y": torch.ones(2)}, path)
    with SafetensorsFile(path) as f:
        x = f.get("x")
    x[0] = 100.0  # the returned tensor owns its memory (the map is closed by now)
    assert load_file(path)["x"][0] == 0.0


@pytest.mark.parametrize(
    "case, match",
    [
        ("header_too_large", r"header length 1000 is larger than the file"),
        ("header_over_limit", r"exceeds the .*-byte limit"),
        ("too_short", r"too short for the 8-byte header length"),
        ("bad_json", r"not valid UTF-8 JSON"),
        ("not_object", r"header must be a JSON object"),
        ("offsets_out_of_range", r"tensor 'w'.*outside the data area of 16 bytes"),
        ("truncated", r"tensor 'w'.*outside the data area.*truncated"),
        ("wrong_byte_length", r"tensor 'w'.*holds 12 bytes but shape \[4\] of F32 needs 16"),
        ("unknown_dtype", r"tensor 'w'.*unknown dtype 'F8_E4M3'"),
        ("out_of_order", r"tensor 'w'.*data_offsets \[16, 0\] are out of order"),
        ("overlap", r"tensor 'v'.*overlaps tensor 'w'"),
        ("hole", r"bytes \[16, 20\) before tensor 'v' belong to no tensor"),
        ("missing_field", r"tensor 'w'.*has no 'shape'"),
        ("bad_shape", r"tensor 'w'.*shape must be a list of non-negative ints"),
        ("bad_metadata", r"__metadata__ must map strings to strings"),
    ],
)
def test_malformed_files_raise_named_errors(tmp_path, case, match):
    path = tmp_path / f"{case}.safetensors"
    data16 = bytes(16)
    if case == "header_too_large":
        _write_raw(path, {"w": _f32_entry([4], 0, 16)}, data16, header_len=1000)
    elif case == "header_over_limit":
        _write_raw(path, b"{}", header_len=1 << 40)
    elif case == "too_short":
        path.write_bytes(b"\x01\x02")
    elif case == "bad_json":
        _write_raw(path, b'{"w": {"dtype": "F32", ', data16)
    elif case == "not_object":
        _write_raw(path, b"[1, 2]")
    elif case == "offsets_out_of_range":
        _write_raw(path, {"w": _f32_entry([8], 0, 32)}, data16)
    elif case == "truncated":
        full = tmp_path / "full.st"
        save_file({"w": torch.ones(4)}, str(full))
        path.write_bytes(full.read_bytes()[:-3])
    elif case == "wrong_byte_length":
        _write_raw(path, {"w": _f32_entry([4], 0, 12)}, bytes(12))
    elif case == "unknown_dtype":
        _write_raw(path, {"w": _f32_entry([4], 0, 16, dtype="F8_E4M3")}, data16)
    elif case == "out_of_order":
        _write_raw(path, {"w": _f32_entry([4], 16, 0)}, data16)
    elif case == "overlap":
        _write_raw(path, {"w": _f32_entry([4], 0, 16), "v": _f32_entry([2], 8, 16)}, data16)
    elif case == "hole":
        _write_raw(path, {"w": _f32_entry([4], 0, 16), "v": _f32_entry([1], 20, 24)}, bytes(24))
    elif case == "missing_field":
        _write_raw(path, {"w": {"dtype": "F32", "data_offsets": [0, 16]}}, data16)
    elif case == "bad_shape":
        _write_raw(path, {"w": _f32_entry([-4], 0, 16)}, data16)
    elif case == "bad_metadata":
        _write_raw(path, {"__metadata__": {"n": 3}, "w": _f32_entry([4], 0, 16)}, data16)
    with pytest.raises(SafetensorsError, match=match) as info:
        SafetensorsFile(str(path))
    assert str(path) in str(info.value)  # every message names the file
    assert isinstance(info.value, ValueError)


def test_unknown_tensor_name_is_a_key_error(tmp_path):
    path = str(tmp_path / "m.st")
    save_file({"x": torch.ones(1)}, path)
    with SafetensorsFile(path) as f, pytest.raises(KeyError, match="no tensor 'y'"):
        f.get("y")


def test_writer_refuses_unsupported_dtype(tmp_path):
    with pytest.raises(SafetensorsError, match="tensor 'c'.*unsupported dtype"):
        save_file({"c": torch.zeros(2, dtype=torch.complex64)}, str(tmp_path / "c.st"))
    assert not os.path.exists(tmp_path / "c.st")
