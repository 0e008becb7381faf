"""The Python API's readers (`read`, `read_recording`, `report`), `Scenario.from_dict` and the
progress bars, against the files the CLI wrote: the same numbers, bit for bit. The
co-simulation is a real one: headless SUMO from the pip package, the bridge, and Zenoh on
loopback, as `platoon cosim` runs them."""

import csv
import json
import shutil
import subprocess
import tomllib
from pathlib import Path
from typing import ClassVar

import numpy as np
import platoon
import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "target" / "release" / "platoon"
PAPER = ROOT / "sumo_scenarios" / "paper"


def cli(*args: str, timeout: float = 300) -> None:
    out = subprocess.run(
        [str(BIN), *args], check=False, cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )
    assert out.returncode == 0, out.stderr


def exact_column(path: Path, name: str) -> np.ndarray:
    """A CSV column parsed by Python's own `float`: the reference for pandas' parser."""
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return np.array([float(r[name]) if r[name] else np.nan for r in rows])


def same_table(frame, path: Path) -> None:
    """`frame` holds every column of the CSV at `path`, equal to the number written."""
    header = path.read_text().splitlines()[0].split(",")
    assert list(frame.columns) == header
    for name in header:
        got = frame[name].to_numpy(dtype=float)
        assert np.array_equal(got, exact_column(path, name), equal_nan=True), name


def kept_are_the_trajectories(rec, out: Path, kept: int) -> None:
    """The recording's tracking errors of the first ``kept`` runs are ``out``'s
    trajectories.csv, bit for bit."""
    rows = rec.tracking[rec.tracking["run"] < kept]
    traj = out / "trajectories.csv"
    assert np.array_equal(rows["zeta"].to_numpy(), exact_column(traj, "zeta"))
    for c in ["run", "step", "vehicle"]:
        assert np.array_equal(rows[c].to_numpy(), exact_column(traj, c).astype(int)), c


@pytest.fixture(scope="module")
def cosim_dir(tmp_path_factory) -> Path:
    """30 co-simulated runs of the straight road, three kept: run 23 has its command clipped
    once, so the recording holds an event."""
    out = tmp_path_factory.mktemp("cosim")
    cli(
        "cosim",
        str(ROOT / "sumo_scenarios" / "straight" / "straight.toml"),
        "--runs",
        "30",
        "--keep-trajectories",
        "3",
        "--out",
        str(out),
    )
    return out


def test_read_recording_round_trips_the_cosimulation(cosim_dir):
    rec = platoon.read_recording(cosim_dir / "cosim.mcap")
    assert rec.runs == list(range(30))
    assert rec.scenario_file.name == "straight.toml"
    scenario = rec.scenario()
    assert scenario.name == "straight"
    steps, n = scenario.steps + 1, scenario.followers
    assert rec.tracking.shape == (30 * steps * n, 4)
    # The kept runs' tracking errors are trajectories.csv's, bit for bit.
    kept_are_the_trajectories(rec, cosim_dir, 3)
    # The events are departures.json's, row for row.
    events = json.loads((cosim_dir / "departures.json").read_text())["events"]
    assert len(events) >= 1
    assert rec.events.to_dict("records") == [
        {k: e[k] for k in ["run", "kind", "vehicle", "first_step", "steps"]} for e in events
    ]
    # The leader's trajectory starts at 0 in the paper's frame, one row per run and step.
    assert rec.leader.shape == (30 * steps, 3)
    assert (rec.leader[rec.leader["step"] == 0]["y0"] == 0).all()


def test_read_recording_reads_a_preset_cosimulation(tmp_path):
    """A co-simulation of Plexe's PLOEG on SUMO's CC model (a look-ahead file): its recording
    reads back with the file's own steps, every run complete, the kept runs' tracking errors
    trajectories.csv's bit for bit."""
    cli(
        "cosim",
        str(ROOT / "sumo_scenarios" / "plexe" / "ploeg.toml"),
        "--runs",
        "6",
        "--keep-trajectories",
        "2",
        "--out",
        str(tmp_path),
    )
    rec = platoon.read_recording(tmp_path / "cosim.mcap")
    assert rec.runs == list(range(6))
    scenario = rec.scenario()
    assert scenario.kind == "look-ahead"
    steps, n = scenario.steps + 1, scenario.followers
    assert rec.tracking.shape == (6 * steps * n, 4)
    kept_are_the_trajectories(rec, tmp_path, 2)


def test_read_gives_an_output_folders_files(cosim_dir):
    o = platoon.read(cosim_dir)
    same_table(o.stats, cosim_dir / "stats.csv")
    same_table(o.trajectories, cosim_dir / "trajectories.csv")
    assert o.summary == json.loads((cosim_dir / "summary.json").read_text())
    assert o.analysis == json.loads((cosim_dir / "analysis.json").read_text())
    assert o.timing == json.loads((cosim_dir / "timing.json").read_text())
    assert list(o.departures.columns) == ["run", "kind", "vehicle", "first_step", "steps"]
    assert o.departures.to_dict("records") == o.recording.events.to_dict("records")
    assert o.recording.runs == list(range(30))


def test_read_of_a_simulation_is_simulate(tmp_path):
    """`read` of a `platoon simulate` folder gives the tables `platoon.simulate` returns for
    the same seed."""
    path = PAPER / "homogeneous-p090.toml"
    cli("simulate", str(path), "--runs", "300", "--seed", "3", "--out", str(tmp_path))
    o = platoon.read(tmp_path)
    sim = platoon.simulate(platoon.Scenario.load(str(path)), 300, seed=3)
    mine = sim.to_pandas()
    assert list(o.stats.columns) == list(mine.columns)
    assert np.array_equal(o.stats.to_numpy(dtype=float), mine.to_numpy(), equal_nan=True)
    assert o.summary == sim.summary
    assert o.recording is None and o.departures is None and o.timing is None


def test_read_refuses_a_folder_that_is_not_an_output(tmp_path):
    with pytest.raises(ValueError, match=r"summary\.json.*output folder"):
        platoon.read(tmp_path)
    (tmp_path / "cosim.mcap").write_bytes(b"not mcap")
    with pytest.raises(ValueError, match=r"cosim\.mcap"):
        platoon.read_recording(tmp_path / "cosim.mcap")


def test_report_rebuilds_the_clis_report(cosim_dir, tmp_path):
    """`platoon.report` writes the report.html the CLI wrote, byte for byte."""
    folder = tmp_path / "copy"
    shutil.copytree(cosim_dir, folder)
    written = (folder / "report.html").read_bytes()
    (folder / "report.html").unlink()
    assert platoon.report(folder) == folder / "report.html"
    assert (folder / "report.html").read_bytes() == written
    with pytest.raises(ValueError, match=r"summary\.json"):
        platoon.report(tmp_path)


@pytest.mark.parametrize(
    "path",
    [
        PAPER / "to-hold.toml",
        PAPER / "common-shock-heterogeneous.toml",
        ROOT / "sumo_scenarios" / "checks" / "bursty-per-link-mss.toml",
        ROOT / "sumo_scenarios" / "straight" / "straight.toml",
    ],
    ids=lambda p: p.stem,
)
def test_from_dict_is_the_file(path):
    """A dict of the file's keys is the file: the same analysis (the SUMO scene's network is
    found beside `path`)."""
    d = tomllib.loads(path.read_text())
    a = platoon.analyze(platoon.Scenario.from_dict(d, path=str(path)))
    b = platoon.analyze(platoon.Scenario.load(str(path)))
    assert a.to_dict() == b.to_dict()


def test_from_dict_names_the_field():
    d = tomllib.loads((PAPER / "to-hold.toml").read_text())
    d["vehicles"][0]["p"] = 1.5
    with pytest.raises(platoon.ScenarioError, match=r"field `vehicles\[0\]\.p`: expected an arrival"):
        platoon.Scenario.from_dict(d)
    d["vehicles"][0]["p"] = None
    with pytest.raises(platoon.ScenarioError, match=r"vehicles\[0\]\.p: a NoneType"):
        platoon.Scenario.from_dict(d)
    # numpy numbers are numbers.
    d["vehicles"][0]["p"] = np.float64(0.9)
    assert platoon.Scenario.from_dict(d).followers == d["vehicles"][0]["count"]


class FakeBar:
    """Stands in for tqdm.auto.tqdm: records what the API asked of it."""

    made: ClassVar[list["FakeBar"]] = []

    def __init__(self, total, unit, delay, leave):
        self.total, self.unit, self.done, self.closed = total, unit, 0, False
        FakeBar.made.append(self)

    def update(self, n):
        self.done += n

    def close(self):
        self.closed = True


def test_long_calls_move_a_progress_bar_to_the_end(monkeypatch):
    """The bar counts every run, grid point and step, and is closed; the numbers are those of
    the call without a bar."""
    import tqdm
    import tqdm.auto

    s = platoon.Scenario.load(str(PAPER / "homogeneous-p090.toml"))
    plain = platoon.simulate(s, 500, seed=1, progress=False)
    monkeypatch.setattr(tqdm.auto, "tqdm", FakeBar)  # with ipywidgets
    monkeypatch.setattr(tqdm, "tqdm", FakeBar)  # without
    shown = platoon.simulate(s, 500, seed=1)
    assert np.array_equal(plain.simulated_variance, shown.simulated_variance, equal_nan=True)
    platoon.sweep(s, {"vehicles.1.p": np.linspace(0.5, 1, 7)})
    pred = platoon.predict(s)
    assert [(b.unit, b.total, b.done, b.closed) for b in FakeBar.made] == [
        ("run", 500, 500, True),
        ("point", 7, 7, True),
        ("step", s.steps + 1, pred.mean.shape[0], True),
    ]
