#!/usr/bin/env bash
# Creates the project's Python environment in .venv (git-ignored) with the bridge and its
# pinned dependencies from PyPI (eclipse-sumo, libsumo, eclipse-zenoh: no system SUMO), plus
# the test tools. With --with-ns3 it also installs ns-3 for `[channels] model = "ns3"`: the
# ns3==3.44.post0 wheel with cppyy, pinned in bridge/pyproject.toml's `ns3` extra. That is
# about 600 MB, and cppyy's C++ part compiles from source on install (minutes on 2 cores), so
# the demo leaves it out and tests/run.sh asks for it. Idempotent: reinstalls only when bridge/pyproject.toml changes. No Rust is
# built here: `platoon` is built by cargo, and the Python API (`import platoon`) by
# tools/setup-python-api.sh, which the tests run and the demo does not need.
set -euo pipefail
cd "$(dirname "$0")/.."
py=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$py" -m venv .venv
fi
extras=test
case "${1:-}" in
  --with-ns3) extras=test,ns3 ;;
  "") ;;
  *) echo "tools/setup-venv.sh: unknown option $1 (the one option is --with-ns3)" >&2; exit 2 ;;
esac
# The stamp holds the pyproject's hash and the extras installed with it: an environment with
# ns-3 serves a call without it too.
stamp=.venv/.platoon-bridge-stamp
hash=$(sha256sum bridge/pyproject.toml | cut -d' ' -f1)
have=$(cat "$stamp" 2>/dev/null || true)
if [ "$have" != "$hash $extras" ] && [ "$have" != "$hash test,ns3" ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e "bridge[$extras]"
  echo "$hash $extras" > "$stamp"
fi
