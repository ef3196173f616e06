#!/usr/bin/env bash
# The Python lint of CI: flake8 (Debian's python3-flake8, configured by .flake8) on every
# Python file of model_export/, client/python/, scripts/, tests/ and tools/. Exit status 0
# when clean, 1 with one line per finding.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
/usr/bin/python3 -m flake8 model_export client/python scripts tests tools
echo "check_python_lint: clean"
