#!/usr/bin/env bash
# Creates the project's Python environment in .venv (git-ignored) with the bridge and its
# pinned dependencies from PyPI (eclipse-sumo, libsumo, eclipse-zenoh: no system SUMO), ns-3
# (the ns3==3.44.post0 wheel with cppyy, pinned in bridge/pyproject.toml's `ns3` extra, for
# `[channels] model = "ns3"`), plus the test tools. Idempotent: reinstalls only when bridge/pyproject.toml changes. No Rust is
# built here: `platoon` is built by cargo, and the Python API (`import platoon`) by
# tools/setup-python-api.sh, which the tests run and the demo does not need.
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
  .venv/bin/python -m pip install --quiet -e "bridge[test,ns3]"
  echo "$want" > "$stamp"
fi
