"""Process setup shared by the CLI entry points; import it before torch.

Contract
- ``prepare_process()``: sets OPENBLAS_NUM_THREADS=2 unless the caller already chose a value
  (on the 2-core build box OpenBLAS parallelises GEMM; torch's own OpenMP threads only
  contend with it, so CLIs also call ``torch.set_num_threads(1)``), then makes the output
  byte-reproducible: TorchScript writes a module's constants in Python set order, which
  depends on string hashing, so unless PYTHONHASHSEED is already "0" the process re-executes
  itself once (same interpreter, same argv) with PYTHONHASHSEED=0. Same inputs then give
  identical .pt files and checksums.
- Imports nothing but the standard library.
"""

import os
import sys


def prepare_process() -> None:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "2")
    if os.environ.get("PYTHONHASHSEED") != "0":
        os.environ["PYTHONHASHSEED"] = "0"
        sys.stdout.flush()
        os.execv(sys.executable, [sys.executable] + sys.orig_argv[1:])
