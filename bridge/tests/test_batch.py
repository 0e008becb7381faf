"""Batches (``platoon cosim --batch B``) against a real, headless SUMO: B runs in one SUMO on
tiled copies of the scene. The copies never touch (no vehicle of copy j is ever on an edge of
another copy, background traffic and traffic lights included), each copy's platoon moves
exactly as the same platoon alone, and the tiled files are cached."""

from array import array
from pathlib import Path

import pytest

from platoon_bridge import link, tiles, wire
from platoon_bridge.batch import Batch, Flat
from platoon_bridge.batch import encode as batch_message
from platoon_bridge.config import Member
from platoon_bridge.scene import Scene, SceneConfig

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "sumo_scenarios"


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    """Every test tiles from scratch, in a cache of its own."""
    monkeypatch.setenv("PLATOON_CACHE", str(tmp_path / "cache"))


def members(n):
    return [Member(vid="leader", length=5.0, min_gap=0.0)] + [
        Member(vid=f"f{i}", length=5.0, min_gap=2.0) for i in range(1, n)
    ]


def motorway(**kw):
    d = SCENES / "motorway"
    return SceneConfig(
        net=str(d / "motorway.net.xml"),
        routes=[str(d / "traffic.rou.xml")],
        route=["main_in", "main_out"],
        members=members(6),
        step_length=1.0,
        depart_pos=400.0,
        seed=7,
        respect_limits=True,
        vtype={"accel": 2.6, "decel": 4.5, "max_speed": 40.0},
        leader_driven_by_sumo=True,
        **kw,
    )


def urban():
    d = SCENES / "urban"
    return SceneConfig(
        net=str(d / "urban.net.xml"),
        routes=[str(d / "traffic.rou.xml")],
        route=["art0", "art1", "art2", "art3", "art4"],
        members=members(5),
        step_length=1.0,
        depart_pos=100.0,
        seed=11,
        respect_limits=True,
        vtype={"accel": 2.6, "decel": 4.5, "max_speed": 16.0},
        leader_driven_by_sumo=True,
    )


def straight():
    return SceneConfig(
        net=str(SCENES / "straight" / "straight.net.xml"),
        route=["road"],
        members=members(4),
        step_length=0.5,
        depart_pos=200.0,
        seed=1,
    )


def command(k, state, speed):
    n = len(state.position)
    speeds = array("d", [speed(k, i) for i in range(n)])
    return wire.Command(seq=k, run=state.run, speed=speeds, theta=bytearray([1] * n))


def follow(k, i):
    """The leader left to SUMO, the followers at a speed that changes over time."""
    return float("nan") if i == 0 else 8.0 + 3.0 * ((k // 10) % 3)


def copy_of(name: str) -> str:
    return name.lstrip(":").split("_", 1)[0]


@pytest.mark.parametrize("scene", [motorway, urban], ids=["motorway", "urban"])
def test_no_vehicle_of_a_copy_is_ever_on_another_copy(scene):
    b = 3
    seen = {f"r{j}": set() for j in range(b)}
    with Batch(config=scene(), runs=[10, 11, 12]) as batch:
        sim = batch.sim
        # Every id of the tiled scene belongs to a copy: edges, junction lanes, traffic lights.
        assert all(copy_of(e) in seen for e in sim.edge.getIDList())
        lights = sim.trafficlight.getIDList()
        assert all(copy_of(t) in seen for t in lights)
        assert len(lights) == (4 * b if scene is urban else 0)
        states = batch.insert()
        assert [s.run for s in states] == [10, 11, 12]
        for k in range(150):
            states = batch.step([command(k, s, follow) for s in states])
            for v in sim.vehicle.getIDList():
                own, road = copy_of(v), copy_of(sim.vehicle.getRoadID(v))
                assert own == road, f"step {k}: {v} of copy {own} on {sim.vehicle.getRoadID(v)}"
                seen[own].add(v)
    # Each copy had its own background traffic, not just its platoon.
    assert all(len(v) > 20 for v in seen.values()), {j: len(v) for j, v in seen.items()}


def test_each_copy_moves_exactly_as_the_platoon_alone():
    """The ideal road: every copy's states equal, bit for bit, those of the same run alone on
    the scene's own net (what makes batched ensembles byte-identical to unbatched ones)."""

    def speeds(k, i):
        return 0.25 * k + 0.5 * i

    with Scene(config=straight()) as s:
        alone = [s.insert()]
        for k in range(60):
            alone.append(s.step(command(k, alone[-1], speeds)))
    with Batch(config=straight(), runs=[0, 1, 2, 3]) as batch:
        states = batch.insert()
        copies = [states]
        flat = []
        for k in range(60):
            states = batch.step([command(k, st, speeds) for st in states])
            # The common case is read flat; either way the message is the batch of the states.
            flat.append(isinstance(states, Flat))
            assert batch_message(states) == wire.encode_batch(k + 1, [s.encode() for s in list(states)])
            copies.append(states)
    # The followers are faster than the leader: flat until they collide (at step 8), whose
    # step every copy reads alone.
    assert flat[:8] == [True] * 8 and not flat[8]
    for k, (a, row) in enumerate(zip(alone, copies, strict=True)):
        for j, c in enumerate(row):
            assert c.run == j
            for name in ("position", "speed", "gap", "between", "flags"):
                assert list(getattr(c, name)) == pytest.approx(list(getattr(a, name)), abs=0, nan_ok=True), (
                    k,
                    j,
                    name,
                )


def test_tiled_files_are_cached_and_rewritten_per_copy():
    net = str(SCENES / "motorway" / "motorway.net.xml")
    rou = str(SCENES / "motorway" / "traffic.rou.xml")
    first = tiles.tiled(net, [rou], [], 2)
    stamp = Path(first.net).stat().st_mtime_ns
    again = tiles.tiled(net, [rou], [], 2)
    assert again == first and Path(again.net).stat().st_mtime_ns == stamp
    assert len(first.routes) == 2 and first.spacing >= 1000.0
    text = Path(first.routes[1]).read_text()
    assert 'id="r1_motorway"' in text and 'edges="r1_main_in r1_main_out"' in text
    assert 'type="r1_car"' in text and "r0_" not in text


def test_a_step_out_of_the_common_case_reads_every_copy_alone():
    """A negative command in one copy (clipped), then a NaN (the member left to SUMO): those
    steps go through every copy's own Scene.apply and Scene.stepped, the steps around them
    through the flat path, and every copy's states still equal those of the same run alone,
    flags included, whichever path each step took."""

    def speeds(run):
        def f(k, i):
            if run == 1 and i == 3 and 10 <= k < 13:
                return -1.0  # the last member: clipped to 0 and flagged
            if run == 2 and i == 3 and 20 <= k < 22:
                return float("nan")  # left to SUMO for two steps
            return 6.0 + 0.1 * k - 0.5 * i  # the gaps open: nobody collides

        return f

    alone = {}
    for run in range(3):
        with Scene(config=straight(), run=run) as s:
            got = [s.insert()]
            for k in range(40):
                got.append(s.step(command(k, got[-1], speeds(run))))
            alone[run] = got
    paths = []
    with Batch(config=straight(), runs=[0, 1, 2]) as batch:
        states = batch.insert()
        rows = [list(states)]
        for k in range(40):
            states = batch.step([command(k, st, speeds(st.run)) for st in states])
            paths.append(isinstance(states, Flat))
            assert batch_message(states) == wire.encode_batch(k + 1, [s.encode() for s in list(states)])
            rows.append(list(states))
    # Both paths taken: flat before the clipped steps and after the NaN steps are over.
    assert paths[:10] == [True] * 10 and not any(paths[10:13]) and not any(paths[20:22])
    assert all(paths[30:])
    for k, row in enumerate(rows):
        for j, c in enumerate(row):
            a = alone[j][k]
            assert c.encode() == a.encode(), (k, j)
    assert alone[1][11].flags[3] == wire.CLIPPED, "the clipped command is flagged"


def test_parts_are_halves_of_large_batches_only():
    assert link.parts(75, 11) == [(0, 38), (38, 75)]
    assert link.parts(12, 11) == [(0, 12)]  # 132 vehicles: one message
    assert link.parts(1, 1000) == [(0, 1)]
    for runs, n in [(24, 11), (75, 11), (3, 100), (2, 200)]:
        got = link.parts(runs, n)
        assert got[0][0] == 0 and got[-1][1] == runs
        assert all(a < b and b == c for (a, b), (c, _) in zip(got, got[1:] + [(runs, 0)]))


def test_a_step_in_parts_is_the_step_of_the_whole_batch():
    """The states of a step read in two parts (the pipelined bridge) equal the step of the
    whole batch, whichever part goes the flat path, and the phases are per step."""

    def speeds(run):
        def f(k, i):
            if run == 3 and i == 3 and k == 5:
                return -1.0  # the second part out of the common case at step 5
            return 6.0 + 0.1 * k - 0.5 * i

        return f

    with Batch(config=straight(), runs=[0, 1, 2, 3]) as whole:
        states = whole.insert()
        want = [list(states)]
        for k in range(12):
            states = whole.step([command(k, st, speeds(st.run)) for st in states])
            want.append(list(states))
    with Batch(config=straight(), runs=[0, 1, 2, 3]) as batch:
        states = list(batch.insert())
        got = [states]
        for k in range(12):
            for a, b in [(0, 2), (2, 4)]:
                batch.apply(a, b, [command(k, st, speeds(st.run)) for st in states[a:b]])
            batch.advance()
            first, second = batch.read(0, 2), batch.read(2, 4)
            assert isinstance(first, Flat) and isinstance(second, Flat) == (k != 5), k
            assert batch_message(first) == wire.encode_batch(k + 1, [s.encode() for s in list(first)])
            states = list(first) + list(second)
            got.append(states)
        assert all(len(v) == 12 for v in batch.phases.ns.values() if v), batch.phases.ns
    assert [[s.encode() for s in row] for row in got] == [[s.encode() for s in row] for row in want]
