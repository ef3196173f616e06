"""The real seam-server as a child process, for the Python integration tests.

Contract
- ``running_server(startup_timeout_s)`` is a context manager: it starts $SEAM_SERVER_BINARY
  on the tiny bundle from $SEAM_TEST_DATA_DIR, on a free loopback port (found through
  --port-file, so no port is guessed), with /metrics off and warnings-only logs, and yields
  "127.0.0.1:PORT" once the port file is written. A server that exits or does not start in
  time fails the test. On exit it sends SIGTERM and asserts a clean exit (status 0) within
  30 s: the graceful drain is part of what is tested.
"""
import contextlib
import os
import signal
import subprocess
import tempfile
import time

import pytest


@contextlib.contextmanager
def running_server(startup_timeout_s: float = 60.0, model_args=None):
    """model_args: what to serve (default: --model with the tiny bundle)."""
    binary = os.environ["SEAM_SERVER_BINARY"]
    bundle = os.path.join(os.environ["SEAM_TEST_DATA_DIR"], "tiny")
    model_args = list(model_args) if model_args else ["--model", bundle]
    with tempfile.TemporaryDirectory() as tmp:
        port_file = os.path.join(tmp, "port")
        proc = subprocess.Popen([binary, *model_args, "--listen", "127.0.0.1:0", "--metrics", "",
                                 "--port-file", port_file, "--log-level", "warn"])
        deadline = time.monotonic() + startup_timeout_s
        while not (os.path.exists(port_file) and open(port_file).read().strip()):
            if proc.poll() is not None or time.monotonic() > deadline:
                proc.kill()
                pytest.fail("seam-server did not start")
            time.sleep(0.05)
        yield f"127.0.0.1:{int(open(port_file).read())}"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
