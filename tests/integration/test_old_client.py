"""The model repository's proto change is backwards compatible (issue 24): a client built from
the contract before model names and versions, and seam-cli without its version flags, work
against a seam-server serving a repository of two versions.

The "old" contract is the current policy.proto with every field and type the repository added
removed; the test checks the removal took (so it cannot pass against the new stubs), generates
Python stubs from it with protoc, and talks to the server through them. Run by CTest with
SEAM_SERVER_BINARY, SEAM_CLI_BINARY and SEAM_TEST_DATA_DIR set.
"""
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import grpc
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "client" / "python"))
import seam_client  # noqa: E402
from seam_server_process import running_server  # noqa: E402

# Field declarations the repository added to the contract, by message.
ADDED_FIELDS = {
    "InferRequest": ("model_name", "model_version", "version_label"),
    "InferResponse": ("model_name", "model_version"),
    "GetMetadataRequest": ("model_name", "model_version", "version_label"),
    "ModelMetadata": ("version", "models"),
}


def top_level_varint(data, number):
    """The varint field `number` of a serialized message (the wire format walked by hand, so
    the check needs no stubs of the new contract)."""
    def varint(i):
        value, shift = 0, 0
        while True:
            byte = data[i]
            value |= (byte & 0x7F) << shift
            i += 1
            if byte < 0x80:
                return value, i
            shift += 7
    i, found = 0, None
    while i < len(data):
        tag, i = varint(i)
        field, wire = tag >> 3, tag & 7
        if wire == 0:
            value, i = varint(i)
            if field == number:
                found = value
        elif wire == 1:
            i += 8
        elif wire == 2:
            length, i = varint(i)
            i += length
        elif wire == 5:
            i += 4
        else:
            raise ValueError(f"wire type {wire}")
    return found


def old_contract(text):
    """policy.proto as it was before the repository: the added fields and types removed."""
    out, message = [], None
    skipping = False
    for line in text.splitlines():
        header = re.match(r"^(message|enum) (\w+) \{", line)
        if header:
            message = header.group(2)
            skipping = message in ("ModelVersionStatus", "ModelVersionState")
        if skipping:
            if line.startswith("}"):
                skipping = False
            continue
        field = re.match(r"^\s+[\w.]+(?: [\w.]+)* (\w+) = \d+;", line)
        if field and field.group(1) in ADDED_FIELDS.get(message, ()):
            continue
        out.append(line)
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def old_pb2():
    work = Path(tempfile.mkdtemp(prefix="seam_old_proto_"))
    (work / "src" / "seam" / "v1").mkdir(parents=True)
    (work / "src" / "seam" / "v1" / "policy.proto").write_text(old_contract((ROOT / "proto/seam/v1/policy.proto").read_text()))
    (work / "out").mkdir()
    protoc, plugin = shutil.which("protoc"), shutil.which("grpc_python_plugin")
    assert protoc and plugin, "protoc and grpc_python_plugin (Debian's protobuf-compiler-grpc) are needed"
    subprocess.run([protoc, f"-I{work / 'src'}", f"--python_out={work / 'out'}", f"--grpc_python_out={work / 'out'}",
                    f"--plugin=protoc-gen-grpc_python={plugin}", "seam/v1/policy.proto"], check=True)
    sys.path.insert(0, str(work / "out"))
    import importlib
    pb2 = importlib.import_module("seam.v1.policy_pb2")
    pb2_grpc = importlib.import_module("seam.v1.policy_pb2_grpc")
    yield pb2, pb2_grpc
    sys.path.remove(str(work / "out"))
    shutil.rmtree(work, ignore_errors=True)


@pytest.fixture(scope="module")
def repository():
    with tempfile.TemporaryDirectory(prefix="seam_old_client_repo_") as repo:
        for version in (1, 2):
            shutil.copytree(Path(os.environ["SEAM_TEST_DATA_DIR"]) / "tiny", Path(repo) / "tiny" / str(version))
        with running_server(startup_timeout_s=60, model_args=["--model-repository", repo, "--version-policy", "all"]) \
                as target:
            yield target


def test_the_old_contract_really_lacks_the_new_fields(old_pb2):
    pb2, _ = old_pb2
    for message, fields in ADDED_FIELDS.items():
        names = set(getattr(pb2, message).DESCRIPTOR.fields_by_name)
        assert not names & set(fields), (message, names & set(fields))
    assert "ModelVersionStatus" not in pb2.DESCRIPTOR.message_types_by_name


def test_an_old_client_gets_metadata_chunks_and_sessions_from_the_newest_version(old_pb2, repository):
    pb2, pb2_grpc = old_pb2
    with grpc.insecure_channel(repository) as channel:
        stub = pb2_grpc.PolicyServiceStub(channel)
        meta = stub.GetMetadata(pb2.GetMetadataRequest(), timeout=30)
        assert (meta.horizon, meta.real_action_dim) == (50, 7)
        obs = seam_client.random_observation(meta, np.random.default_rng(2))
        request = seam_client.build_infer_request(pb2, method="seam", seed=5, **obs)
        reply = stub.Infer(request, timeout=30)
        assert len(reply.actions.data) == 50 * 7 * 4
        # The fields it does not know travel as unknown fields: the newest version answered
        # (InferResponse.model_version is field 9).
        assert top_level_varint(reply.SerializeToString(), 9) == 2
        session = stub.StartSession(pb2.StartSessionRequest(), timeout=30).session_id
        first = stub.Infer(seam_client.build_infer_request(pb2, seed=6, session=(session, 0, 0), **obs), timeout=30)
        second = stub.Infer(seam_client.build_infer_request(pb2, method="seam", seed=7,
                                                            session=(session, first.chunk_id, 10), **obs), timeout=30)
        assert second.guidance.applied == pb2.GUIDANCE_METHOD_SEAM
        stub.EndSession(pb2.EndSessionRequest(session_id=session), timeout=30)


def test_seam_cli_without_version_flags(repository, tmp_path):
    cli = os.environ["SEAM_CLI_BINARY"]
    observation = tmp_path / "observation.json"
    observation.write_text(json.dumps({"prompt": "pick up the cube", "state": [0.1] * 8}))
    metadata = subprocess.run([cli, "metadata", "--target", repository], capture_output=True, text=True, timeout=60)
    assert metadata.returncode == 0, metadata.stderr
    assert json.loads(metadata.stdout)["horizon"] == 50
    infer = subprocess.run([cli, "infer", "--target", repository, "--observation", str(observation), "--seed", "3"],
                           capture_output=True, text=True, timeout=60)
    assert infer.returncode == 0, infer.stderr
    assert json.loads(infer.stdout)["model_version"] == 2
