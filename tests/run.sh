#!/usr/bin/env bash
# Runs every test of the project: the linters (clippy, ruff), the Rust workspace (unit,
# property and integration tests, the paper's examples included), the Python bridge against a
# real headless SUMO and a real Zenoh session on loopback, the Python API, and the check that
# no build step compiles again what another built. Ends with the total wall time.
# Usage: bash tests/run.sh
set -euo pipefail
cd "$(dirname "$0")/.."
started=$(date +%s)
# Where the time goes: each phase says when it starts (docs/testing.md has the profile).
phase() { echo "== tests/run.sh at $(( $(date +%s) - started )) s: $1"; }
mkdir -p target
# The bridge's environment (pip: SUMO, libsumo, Zenoh) is set up beside the lints, which
# compile; neither waits for the other.
bash tools/setup-venv.sh --with-ns3 > target/setup-venv.log 2>&1 &
venv=$!
# Lints first: they fail fast.
phase "lints"
cargo clippy --workspace --all-targets --release --quiet -- -D warnings
cargo fmt --all -- --check
wait "$venv" || { cat target/setup-venv.log; exit 1; }
.venv/bin/ruff check bridge
.venv/bin/ruff format --check bridge
.venv/bin/ruff check --config bridge/pyproject.toml tests/python tools/bench_python_api.py tools/profile-tests.py
.venv/bin/ruff format --check --config bridge/pyproject.toml tests/python tools/bench_python_api.py tools/profile-tests.py
# The Rust tests are built first, then the Python API on top of the same crates (the tests
# run the README's Python), then every test runs. rust/py has no Rust tests.
phase "the tests' build"
cargo test --workspace --exclude platoon-py --release --no-run --quiet
phase "the Python API"
bash tools/setup-python-api.sh
phase "the Rust tests"
cargo test --workspace --exclude platoon-py --release
phase "the Python tests"
.venv/bin/python -m pytest -q --durations=5 bridge/tests
# The Python API (`import platoon`) against the CLI built above.
.venv/bin/python -m pytest -q --durations=5 tests/python
# The paper's examples against the verdicts the paper states ([expect] in each file), with a
# JUnit report as a CI system would read it.
phase "platoon check"
target/release/platoon check sumo_scenarios/paper/*.toml --junit out/check/junit.xml
# Plexe's presets: their verdicts, and the calibrated test of 2,000 Monte-Carlo runs each.
target/release/platoon check sumo_scenarios/plexe/*.toml --runs 2000 --junit out/check/plexe-junit.xml --out out/check/plexe
# The linear look-ahead controller in its three topologies (sumo_scenarios/lookahead/), likewise.
target/release/platoon check sumo_scenarios/lookahead/*.toml --runs 2000 --junit out/check/lookahead-junit.xml --out out/check/lookahead
# Every build step is now a no-op (a fresh clone compiles each crate once).
phase "every build step a no-op"
bash tools/check-builds.sh
echo "tests/run.sh: all passed in $(( $(date +%s) - started )) s"
