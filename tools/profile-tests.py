"""The suite's profile: every test's wall time, the slowest first.

Runs what `bash tests/run.sh` runs as tests (the Rust test binaries of the workspace, built by
`cargo test --no-run`, then the two pytest suites), each test binary as `cargo test` runs it
(from its package's folder, two test threads), and prints the slowest tests with their times,
and each suite's wall time. docs/testing.md holds its output for the current suite.

libtest gives per-test times only behind `-Z unstable-options` (`--report-time`, JSON
output); stable libtest accepts it when RUSTC_BOOTSTRAP is set in the test binary's
environment. It is set here, for the test binaries' run alone, never for a compile: this is a
diagnostic tool, and `tests/run.sh` runs `cargo test` as it is.

Usage: .venv/bin/python tools/profile-tests.py [--top N] [--json FILE]
(after `bash tools/setup-python-api.sh`, so that tests/python can import the API).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def rust_binaries() -> list[tuple[str, Path, Path]]:
    """(name, executable, package folder) of every test binary, built if needed."""
    out = subprocess.run(
        [
            "cargo",
            "test",
            "--workspace",
            "--exclude",
            "platoon-py",
            "--release",
            "--no-run",
            "--message-format=json",
        ],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    bins = []
    for line in out.splitlines():
        m = json.loads(line)
        if m.get("reason") != "compiler-artifact" or not m.get("executable"):
            continue
        if not m["profile"]["test"]:
            continue
        package = Path(m["manifest_path"]).parent
        bins.append((m["target"]["name"], Path(m["executable"]), package))
    return bins


def run_rust(name: str, exe: Path, package: Path) -> tuple[float, list[dict]]:
    env = dict(os.environ, RUSTC_BOOTSTRAP="1")
    started = time.monotonic()
    run = subprocess.run(
        [str(exe), "-Z", "unstable-options", "--format=json", "--report-time"],
        cwd=package,
        env=env,
        check=False,
        capture_output=True,
        text=True,
    )
    wall = time.monotonic() - started
    rows = []
    for line in run.stdout.splitlines():
        try:
            m = json.loads(line)
        except json.JSONDecodeError:
            continue
        if m.get("type") == "test" and m.get("event") in ("ok", "failed"):
            rows.append(
                {
                    "suite": f"rust:{name}",
                    "test": m["name"],
                    "seconds": float(m.get("exec_time", 0.0)),
                    "outcome": m["event"],
                }
            )
    if run.returncode != 0:
        print(f"{name}: exit {run.returncode}\n{run.stderr[-2000:]}", file=sys.stderr)
    return wall, rows


def run_pytest(suite: str) -> tuple[float, list[dict]]:
    report = ROOT / "target" / f"pytest-{suite.replace('/', '-')}.xml"
    started = time.monotonic()
    subprocess.run(
        [sys.executable, "-m", "pytest", "-q", f"--junitxml={report}", suite],
        cwd=ROOT,
        check=False,
        capture_output=True,
        text=True,
    )
    wall = time.monotonic() - started
    rows = []
    for case in ET.parse(report).getroot().iter("testcase"):
        failed = case.find("failure") is not None or case.find("error") is not None
        rows.append(
            {
                "suite": f"pytest:{suite}",
                "test": f"{case.get('classname')}::{case.get('name')}",
                "seconds": float(case.get("time", 0.0)),
                "outcome": "failed" if failed else "ok",
            }
        )
    return wall, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows: list[dict] = []
    walls: list[tuple[str, float, int]] = []
    for name, exe, package in rust_binaries():
        wall, r = run_rust(name, exe, package)
        walls.append((f"rust:{name}", wall, len(r)))
        rows += r
    for suite in ("bridge/tests", "tests/python"):
        wall, r = run_pytest(suite)
        walls.append((f"pytest:{suite}", wall, len(r)))
        rows += r
    rows.sort(key=lambda r: -r["seconds"])
    total = sum(w for _, w, _ in walls)
    print("| suite | tests | wall time (s) |\n|---|---|---|")
    for suite, wall, n in sorted(walls, key=lambda w: -w[1]):
        print(f"| {suite} | {n} | {wall:.1f} |")
    print(f"| all | {len(rows)} | {total:.1f} |\n")
    print("| test | suite | time (s) |\n|---|---|---|")
    for r in rows[: args.top]:
        mark = "" if r["outcome"] == "ok" else " (FAILED)"
        print(f"| `{r['test']}`{mark} | {r['suite']} | {r['seconds']:.1f} |")
    failed = [r for r in rows if r["outcome"] != "ok"]
    print(f"\n{len(rows) - len(failed)} passed, {len(failed)} failed")
    if args.json:
        args.json.write_text(json.dumps({"suites": walls, "tests": rows}, indent=1))
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
