#!/usr/bin/env bash
# Checks that every build step of the project is a no-op once all of them have run, in any
# order: the CLI (`cargo build --release -p platoon-cli`, the demo's), the tests' build, the
# Python API (maturin) and the lints. A step that compiles a crate again means two steps
# resolved that crate's features differently, and a fresh clone would compile it twice
# (rust/unify says how that is kept from happening). Prints each step's time; exits 1 when a
# step compiled anything. tests/run.sh runs it last.
set -euo pipefail
cd "$(dirname "$0")/.."
fail=0
step() {
  local name=$1
  shift
  local log start secs built
  start=$(date +%s.%N)
  if ! log=$("$@" 2>&1); then
    echo "$log"
    echo "check-builds: $name failed"
    exit 1
  fi
  secs=$(python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.1f}')" "$start" "$(date +%s.%N)")
  built=$(grep -E '^\s+(Compiling|Checking) ' <<<"$log" || true)
  if [ -n "$built" ]; then
    echo "check-builds: $name compiled again what was built (${secs} s):"
    echo "$built"
    fail=1
  else
    echo "check-builds: $name: a no-op (${secs} s)"
  fi
}
step "the CLI" cargo build --release -p platoon-cli
step "the tests' build" cargo test --workspace --exclude platoon-py --release --no-run
step "the Python API" .venv/bin/maturin develop --release -m rust/py/Cargo.toml
step "the lints" cargo clippy --workspace --all-targets --release -- -D warnings
step "the CLI, again" cargo build --release -p platoon-cli
exit $fail
