#!/usr/bin/env bash
# Creates the project's Python environment in .venv (git-ignored) with the bridge and its
# pinned dependencies from PyPI (eclipse-sumo, libsumo, eclipse-zenoh: no system SUMO), plus
# the test tools. Idempotent: reinstalls only when bridge/pyproject.toml changes.
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
stamp=.venv/.platoon-bridge-stamp
want=$(sha256sum bridge/pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e "bridge[test]"
  echo "$want" > "$stamp"
fi
# The Python API (`import platoon`, rust/py): built from the workspace by maturin into the
# environment, every time (cargo rebuilds only what changed, seconds when nothing did). pandas
# is for the API's tables and its tests; tqdm draws its progress bars; matplotlib, nbformat,
# nbclient and ipykernel run the example notebook (docs/notebooks/) headless in the tests.
api_tools="maturin==1.16.0 pandas==3.1.1 tqdm==4.70.2 matplotlib==3.11.2 nbformat==5.11.1 nbclient==0.11.0 ipykernel==7.4.0"
if [ "$(cat .venv/.platoon-api-tools 2>/dev/null)" != "$api_tools" ]; then
  # shellcheck disable=SC2086 # one word per package
  .venv/bin/python -m pip install --quiet $api_tools
  echo "$api_tools" > .venv/.platoon-api-tools
fi
.venv/bin/maturin develop --quiet --release -m rust/py/Cargo.toml
