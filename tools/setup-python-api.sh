#!/usr/bin/env bash
# Builds the Python API (`import platoon`, rust/py) into the project's .venv with maturin, on
# top of tools/setup-venv.sh's environment. The tests need it (tests/python, the README's
# Python, the notebook); `platoon` and the demo do not.
#
# maturin builds the extension with the workspace's own feature resolution (rust/unify), so on
# top of a built `platoon` it compiles only pyo3, numpy and rust/py; with nothing changed it
# is a no-op of a few seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup-venv.sh
# pandas is for the API's tables and its tests; tqdm draws its progress bars; matplotlib,
# nbformat, nbclient and ipykernel run the example notebook (docs/notebooks/) headless in the
# tests.
api_tools="maturin==1.16.0 pandas==3.1.1 tqdm==4.70.2 matplotlib==3.11.2 nbformat==5.11.1 nbclient==0.11.0 ipykernel==7.4.0"
if [ "$(cat .venv/.platoon-api-tools 2>/dev/null)" != "$api_tools" ]; then
  # shellcheck disable=SC2086 # one word per package
  .venv/bin/python -m pip install --quiet $api_tools
  echo "$api_tools" > .venv/.platoon-api-tools
fi
.venv/bin/maturin develop --quiet --release -m rust/py/Cargo.toml
