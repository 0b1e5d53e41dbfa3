#!/usr/bin/env bash
# Set up a virtual environment in .venv with everything the project and its tests need.
# torch is pinned to 2.13.0, the CPU build these machines install from local disk.
set -euo pipefail
cd "$(dirname "$0")"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -e ".[test]"
