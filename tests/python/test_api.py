"""The Python API (`import platoon`, rust/py) against the CLI it stands beside: the same
numbers, bit for bit, and the same errors. The CLI is the binary `cargo test` built
(tests/run.sh runs these after it)."""

import json
import subprocess
from pathlib import Path

import numpy as np
import platoon
import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "target" / "release" / "platoon"
PAPER = sorted((ROOT / "sumo_scenarios" / "paper").glob("*.toml"))


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(BIN), *args], check=False, cwd=ROOT, capture_output=True, text=True, timeout=120
    )


def test_there_are_paper_files():
    assert len(PAPER) >= 20


@pytest.mark.parametrize("path", PAPER, ids=lambda p: p.stem)
def test_analyze_is_analyze_json(path):
    got = platoon.analyze(platoon.Scenario.load(str(path)))
    out = cli("analyze", str(path), "--json")
    assert out.returncode == 0, out.stderr
    want = json.loads(out.stdout)
    assert got.to_dict() == want
    assert got.verdict == want["verdict"]
    assert got.mss == want["mss"]
    assert got.rho_mean == want["rho_mean"] and got.rho_variance == want["rho_variance"]


@pytest.mark.parametrize("stem", ["to-hold", "heterogeneous-p082", "common-shock-heterogeneous"])
def test_predict_is_prediction_csv(stem, tmp_path):
    path = ROOT / "sumo_scenarios" / "paper" / f"{stem}.toml"
    p = platoon.predict(platoon.Scenario.load(str(path)))
    out = cli("predict", str(path), "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    csv = np.loadtxt(tmp_path / "prediction.csv", delimiter=",", skiprows=1)
    steps, n = p.mean.shape
    assert csv.shape == (steps * n, 4)
    # The CSV's numbers are the shortest round-trip text of each double: equal, not close.
    assert np.array_equal(csv[:, 2].reshape(steps, n), p.mean)
    assert np.array_equal(csv[:, 3].reshape(steps, n), p.variance)
    table = p.to_pandas()
    assert list(table.columns) == ["step", "vehicle", "mean", "variance"]
    assert np.array_equal(table.to_numpy(), csv)
    doc = json.loads((tmp_path / "prediction.json").read_text())
    assert np.array_equal(np.array(doc["leader"]), p.leader)


def test_bad_input_raises_with_the_field_and_the_clis_text(tmp_path):
    good = (ROOT / "sumo_scenarios" / "paper" / "homogeneous-p090.toml").read_text()
    bad = good.replace("\np = 0.9\n", "\np = 1.5\n", 1)
    assert bad != good
    file = tmp_path / "bad.toml"
    file.write_text(bad)
    with pytest.raises(platoon.ScenarioError) as err:
        platoon.Scenario.load(str(file))
    assert "vehicles[0].p" in str(err.value)
    out = cli("analyze", str(file))
    assert out.returncode != 0
    assert str(err.value) in out.stderr
    # The same text from a string, named by the path given.
    with pytest.raises(platoon.ScenarioError) as err2:
        platoon.Scenario.from_toml(bad, path=str(file))
    assert str(err2.value) == str(err.value)
    assert isinstance(err.value, ValueError)


PRESETS = sorted((ROOT / "sumo_scenarios" / "plexe").glob("*.toml")) + sorted(
    (ROOT / "sumo_scenarios" / "lookahead").glob("*.toml")
)


@pytest.mark.parametrize("path", PRESETS, ids=lambda p: p.stem)
def test_a_preset_file_analyzes_as_analyze_json(path):
    """Look-ahead presets (Plexe's five, the linear controller's topologies, the bursty files) through the
    API: the same object as `platoon analyze --json`, its second-moment radius as
    `rho_variance`."""
    s = platoon.Scenario.load(str(path))
    got = platoon.analyze(s)
    out = cli("analyze", str(path), "--json")
    assert out.returncode == 0, out.stderr
    want = json.loads(out.stdout)
    assert s.kind == "look-ahead" and s.followers == want["followers"] == len(want["vehicles"])
    assert got.to_dict() == want
    assert got.verdict == "mss" and got.mss is True
    assert got.rho_mean == want["rho_mean"] and got.rho_variance == want["rho_second_moment"]


@pytest.mark.parametrize("stem", ["plexe/cacc", "lookahead/linear-two-predecessors"])
def test_a_preset_file_predicts_as_prediction_csv(stem, tmp_path):
    path = ROOT / "sumo_scenarios" / f"{stem}.toml"
    p = platoon.predict(platoon.Scenario.load(str(path)))
    out = cli("predict", str(path), "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    csv = np.loadtxt(tmp_path / "prediction.csv", delimiter=",", skiprows=1)
    steps, n = p.mean.shape
    assert (steps, n) == (601, 7) and csv.shape == (steps * n, 4)
    assert np.array_equal(csv[:, 2].reshape(steps, n), p.mean)
    assert np.array_equal(csv[:, 3].reshape(steps, n), p.variance)
    assert p.variance.max() > 1e-3
    assert p.leader.shape == (steps,)


def test_a_preset_file_simulates_as_platoon_simulate(tmp_path):
    """The same seed gives the CLI's stats.csv and summary.json for a look-ahead file, bit for bit."""
    path = ROOT / "sumo_scenarios" / "lookahead" / "linear-predecessor-leader.toml"
    sim = platoon.simulate(platoon.Scenario.load(str(path)), 200, seed=3, keep=1, progress=False)
    out = cli(
        "simulate",
        str(path),
        "--runs",
        "200",
        "--seed",
        "3",
        "--keep-trajectories",
        "1",
        "--out",
        str(tmp_path),
    )
    assert out.returncode == 0, out.stderr
    csv = np.genfromtxt(tmp_path / "stats.csv", delimiter=",", skip_header=1)
    assert np.array_equal(sim.to_pandas().to_numpy(), csv, equal_nan=True)
    want = json.loads((tmp_path / "summary.json").read_text())
    assert sim.summary == want
    assert sim.conclusion == want["conclusion"] == "prediction confirmed"
    traj = np.genfromtxt(tmp_path / "trajectories.csv", delimiter=",", skip_header=1)
    cols = ["run", "step", "vehicle", "position", "zeta", "theta", "command"]
    got = np.column_stack([sim.trajectories[c].astype(float) for c in cols])
    assert got.shape == traj.shape and got.shape[0] > 0
    assert np.array_equal(got, traj, equal_nan=True)


def test_a_preset_file_sweeps_and_takes_with_(tmp_path):
    """`sweep` over a preset's gain and a link's rate equals `platoon sweep`'s CSV; `with_`
    sets a preset's paths as the sweep does; with runs, `platoon sweep --runs`'s checks."""
    import pandas as pd

    path = ROOT / "sumo_scenarios" / "lookahead" / "linear-predecessor.toml"
    out = cli(
        "sweep",
        str(path),
        "--set",
        "vehicles.1.controller.ka=2:14:4",
        "--set",
        "vehicles.1.p=0.2:1:3",
        "--out",
        str(tmp_path),
    )
    assert out.returncode == 0, out.stderr
    want = pd.read_csv(tmp_path / "sweep.csv", keep_default_na=False, na_values=[""])
    s = platoon.Scenario.load(str(path))
    ka = sorted(set(want["vehicles.1.controller.ka"]))
    p = sorted(set(want["vehicles.1.p"]))
    got = platoon.sweep(s, {"vehicles.1.controller.ka": ka, "vehicles.1.p": p}, progress=False)
    table = got.to_pandas()
    assert np.array_equal(table["rho_mean"].to_numpy(float), want["rho_mean"].to_numpy(float))
    assert list(table["mss"]) == list(want["mss"])
    # Not vacuous: the gain crosses the MSS boundary.
    assert {"holds", "fails"} <= set(want["mss"])
    one = platoon.analyze(s.with_(**{"vehicles.1.controller.ka": ka[-1], "vehicles.1.p": p[0]}))
    assert one.rho_mean == table["rho_mean"].to_numpy(float)[len(p) * (len(ka) - 1)]
    # With runs: every point's check equals `platoon sweep --runs`'s, word for word.
    runs_dir = tmp_path / "runs"
    out = cli("sweep", str(path), "--set", "vehicles.1.p=0.4:0.9:2", "--runs", "200", "--out", str(runs_dir))
    assert out.returncode == 0, out.stderr
    want = pd.read_csv(runs_dir / "sweep.csv", keep_default_na=False, na_values=[""])
    got = platoon.sweep(s, {"vehicles.1.p": sorted(set(want["vehicles.1.p"]))}, runs=200, progress=False)
    table = got.to_pandas()
    for col in ["mean_coverage", "variance_coverage"]:
        assert np.array_equal(table[col].to_numpy(float), want[col].to_numpy(float)), col
    assert list(table["conclusion"]) == list(want["conclusion"])
    assert (runs_dir / "points" / "00001" / "summary.json").exists()


def test_with_sets_the_paths_of_set():
    path = ROOT / "sumo_scenarios" / "paper" / "arrival-rates-case1-p050-p050.toml"
    s = platoon.Scenario.load(str(path))
    a = platoon.analyze(s.with_(**{"vehicles.1.p": 0.3}))
    b = platoon.analyze(s.with_(vehicles__1__p=0.3))
    assert a.to_dict() == b.to_dict()
    assert a.to_dict()["vehicles"][0]["p"] == 0.3
    # The sweep's grid point of the same value is the same analysis.
    assert a.rho_variance != platoon.analyze(s).rho_variance
    with pytest.raises(platoon.ScenarioError, match="vehicles.9.p"):
        s.with_(**{"vehicles.9.p": 0.3})
    with pytest.raises(platoon.ScenarioError, match="must be a number"):
        s.with_(**{"vehicles.1.p": "high"})


def test_simulate_is_platoon_simulate(tmp_path):
    """The same seed gives the CLI's stats.csv, summary.json and trajectories.csv, bit for
    bit (NaN where the CSV has no simulated statistics)."""
    path = ROOT / "sumo_scenarios" / "paper" / "homogeneous-p090.toml"
    sim = platoon.simulate(platoon.Scenario.load(str(path)), 200, seed=7, keep=2)
    out = cli(
        "simulate",
        str(path),
        "--runs",
        "200",
        "--seed",
        "7",
        "--keep-trajectories",
        "2",
        "--out",
        str(tmp_path),
    )
    assert out.returncode == 0, out.stderr
    csv = np.genfromtxt(tmp_path / "stats.csv", delimiter=",", skip_header=1)
    steps, n = sim.predicted_mean.shape
    assert csv.shape == (steps * n, 10)
    table = sim.to_pandas()
    assert list(table.columns) == (tmp_path / "stats.csv").read_text().splitlines()[0].split(",")
    assert np.array_equal(table.to_numpy(), csv, equal_nan=True)
    assert np.array_equal(csv[:, 4].reshape(steps, n), sim.simulated_mean, equal_nan=True)
    want = json.loads((tmp_path / "summary.json").read_text())
    assert sim.summary == want
    assert sim.conclusion == want["conclusion"]
    traj = np.genfromtxt(tmp_path / "trajectories.csv", delimiter=",", skip_header=1)
    cols = ["run", "step", "vehicle", "position", "zeta", "theta", "command"]
    got = np.column_stack([sim.trajectories[c].astype(float) for c in cols])
    assert got.shape == traj.shape and got.shape[0] == 2 * steps * n
    assert np.array_equal(got, traj, equal_nan=True)
    # Another seed, other numbers: the seed is honoured.
    other = platoon.simulate(platoon.Scenario.load(str(path)), 200, seed=8)
    assert not np.array_equal(other.simulated_mean, sim.simulated_mean, equal_nan=True)


def test_simulate_refuses_bad_arguments():
    s = platoon.Scenario.load(str(ROOT / "sumo_scenarios" / "paper" / "to-hold.toml"))
    with pytest.raises(ValueError, match="alpha"):
        platoon.simulate(s, 100, alpha=1.5)
    with pytest.raises(ValueError, match="runs"):
        platoon.simulate(s, 1)


def test_an_ns3_channel_has_no_chain_to_analyse_or_draw():
    # ns-3 decides the losses inside a co-simulation: analysing or drawing the ideal links that
    # stand in before a fit would answer for a channel nobody asked about. The CLI refuses it
    # with the same text.
    # The paper's loops, and Plexe's CACC over look-ahead links.
    for name, swept in (("straight.toml", "headway"), ("plexe-cacc.toml", "engine_lag")):
        _refused_without_a_chain(str(ROOT / "sumo_scenarios" / "ns3" / name), f"vehicles.1.{swept}")


def _refused_without_a_chain(path: str, swept: str) -> None:
    s = platoon.Scenario.load(path)
    for call in (
        lambda: platoon.analyze(s),
        lambda: platoon.predict(s, progress=False),
        lambda: platoon.simulate(s, 10, progress=False),
        lambda: platoon.sweep(s, {swept: [0.4, 0.6]}, progress=False),
    ):
        with pytest.raises(ValueError, match='channels.model = "ns3".*platoon cosim'):
            call()
    out = cli("analyze", path)
    assert out.returncode == 2
    with pytest.raises(ValueError) as err:
        platoon.analyze(s)
    assert str(err.value) in out.stderr


def test_sweep_is_platoon_sweep(tmp_path):
    """The grid's figures equal sweep.csv's for the same grid (the CLI's values, read back from
    its CSV, given to the API as arrays): radii and norms exactly, decisions word for word."""
    import pandas as pd

    path = ROOT / "sumo_scenarios" / "paper" / "arrival-rates-case2-p070-p080.toml"
    out = cli(
        "sweep",
        str(path),
        "--set",
        "vehicles.1.p=0.3:1:8",
        "--set",
        "vehicles.2.p=0.4:1:5",
        "--out",
        str(tmp_path),
    )
    assert out.returncode == 0, out.stderr
    want = pd.read_csv(tmp_path / "sweep.csv", keep_default_na=False, na_values=[""])
    p1 = sorted(set(want["vehicles.1.p"]))
    p2 = sorted(set(want["vehicles.2.p"]))
    s = platoon.Scenario.load(str(path))
    got = platoon.sweep(s, {"vehicles.1.p": np.array(p1), "vehicles.2.p": p2})
    assert got["rho_mean"].shape == (8, 5)
    table = got.to_pandas()
    assert list(table.columns) == list(want.columns)
    for col in want.columns:
        if not pd.api.types.is_numeric_dtype(want[col]):
            # An empty cell of the CSV is the API's "" (string_reason where no figure is
            # infinite).
            assert list(table[col].fillna("")) == list(want[col].fillna("")), col
        else:
            assert np.array_equal(table[col].to_numpy(float), want[col].to_numpy(float), equal_nan=True), col
    # Not vacuous: the grid crosses the MSS boundary.
    assert {"holds", "fails"} <= set(want["mss"])
    with pytest.raises(platoon.ScenarioError, match="vehicles.7.p"):
        platoon.sweep(s, {"vehicles.7.p": [0.5]})


def test_sweep_with_runs_is_platoon_sweep_runs(tmp_path):
    """With `runs`, every point's simulated check equals `platoon sweep --runs`'s: the
    coverages exactly and the conclusion word for word (each point with its scenario's seed)."""
    import pandas as pd

    path = ROOT / "sumo_scenarios" / "paper" / "homogeneous-p090.toml"
    out = cli("sweep", str(path), "--set", "vehicles.1.p=0.5:1:3", "--runs", "200", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    want = pd.read_csv(tmp_path / "sweep.csv", keep_default_na=False, na_values=[""])
    s = platoon.Scenario.load(str(path))
    got = platoon.sweep(s, {"vehicles.1.p": sorted(want["vehicles.1.p"])}, runs=200)
    table = got.to_pandas()
    assert list(table.columns) == [c for c in want.columns if c != "runs_folder"]
    for col in ["mean_coverage", "variance_coverage"]:
        assert np.array_equal(table[col].to_numpy(float), want[col].to_numpy(float)), col
    assert list(table["conclusion"]) == list(want["conclusion"])
    assert got["conclusion"].shape == (3,)
    # Not vacuous: the conclusions differ along the axis (an unstable point is rejected).
    assert len(set(want["conclusion"])) >= 2
    with pytest.raises(ValueError, match="at grid point vehicles.1.p = 0.5: .*runs"):
        platoon.sweep(s, {"vehicles.1.p": [0.5]}, runs=1)


def test_design_is_platoon_design(tmp_path):
    """`platoon.design` returns what `platoon design` writes: design.json's content (but the
    time it took), best.toml and the front files byte for byte, design.csv as a table; and
    `write` writes the same files."""
    import pandas as pd

    path = ROOT / "sumo_scenarios" / "paper" / "homogeneous-p090.toml"
    args = ["--constraints", "variance-string-stable", "--evaluations", "300", "--seed", "5"]
    out = cli("design", str(path), "--out", str(tmp_path / "cli"), *args)
    assert out.returncode == 0, out.stderr
    want = json.loads((tmp_path / "cli" / "design.json").read_text())
    d = platoon.design(
        platoon.Scenario.load(str(path)),
        constraints=["variance-string-stable"],
        evaluations=300,
        seed=5,
        progress=False,
    )
    got = d.json
    for j in (want, got):
        j.pop("seconds")
        j.pop("file")
    assert got == want
    assert d.best == (tmp_path / "cli" / "best.toml").read_text()
    assert d.front == [(tmp_path / "cli" / f"front-{k + 1:02}.toml").read_text() for k in range(len(d.front))]
    table = pd.read_csv(tmp_path / "cli" / "design.csv")
    assert d.evaluations.shape == table.shape and len(table) == want["evaluated"]
    # Not vacuous: the design is string stable where the file's is not.
    assert got["best"]["figures"]["variance_string_stable"] is True
    assert got["file_design"]["figures"]["variance_string_stable"] is False
    d.write(str(tmp_path / "py"))
    assert (tmp_path / "py" / "best.toml").read_text() == d.best
    assert (tmp_path / "py" / "report.html").exists()
