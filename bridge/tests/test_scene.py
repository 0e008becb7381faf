"""The SUMO side against a real, headless SUMO from the pip package: the straight road
realises commanded speeds exactly, and the bridge reports what differs from the model."""

import math
from pathlib import Path

import pytest

from platoon_bridge import wire
from platoon_bridge.scene import Member, Scene, SceneConfig, SceneError

ROOT = Path(__file__).resolve().parents[2]
NET = str(ROOT / "sumo_scenarios" / "straight" / "straight.net.xml")


def config(**kw):
    base = {
        "net": NET,
        "route": ["road"],
        "members": [
            Member(vid="p0", length=5.0, min_gap=0.0),
            Member(vid="p1", length=4.0, min_gap=2.0),
            Member(vid="p2", length=6.0, min_gap=3.0),
        ],
        "step_length": 0.5,
        "depart_pos": 200.0,
        "seed": 1,
    }
    base.update(kw)
    return SceneConfig(**base)


def cmd(seq, speeds):
    from array import array

    return wire.Command(seq=seq, run=0, speed=array("d", speeds), theta=bytearray([1] * len(speeds)))


def test_insertion_at_rest_with_lengths_and_gaps():
    with Scene(config=config()) as s:
        st = s.insert()
        assert st.seq == 0
        assert list(st.position) == [200.0, 193.0, 186.0]  # front bumpers: 200 - 5 - 2, then - 4 - 3
        assert list(st.speed) == [0.0, 0.0, 0.0]
        assert math.isnan(st.gap[0])
        assert list(st.gap[1:]) == [2.0, 3.0]
        assert list(st.flags) == [0, 0, 0]


def test_commanded_speeds_are_realised_exactly():
    ts = 0.5
    with Scene(config=config(step_length=ts)) as s:
        st = s.insert()
        speeds = [[10.0 + 0.37 * k, 9.5 + 0.31 * k, 9.0 + 0.3 * k] for k in range(60)]
        for k, v in enumerate(speeds):
            nxt = s.step(cmd(k, v))
            assert nxt.seq == k + 1
            for i in range(3):
                assert abs(nxt.position[i] - (st.position[i] + v[i] * ts)) < 1e-9, (k, i)
                # The reported speed is the commanded one with the limits off: SUMO's own is it.
                assert nxt.speed[i] == v[i]
                assert s.sim.vehicle.getSpeed(s.ids[i]) == v[i]
            # Without background traffic the gaps come from the positions: SUMO's leader
            # chain gives the same.
            for i in (1, 2):
                lid, g = s.sim.vehicle.getLeader(s.ids[i], 1000.0)
                assert lid == s.ids[i - 1]
                assert abs(nxt.gap[i] - g) < 1e-9, (k, i, nxt.gap[i], g)
            assert all(f == 0 for f in nxt.flags)
            st = nxt


def test_negative_commands_are_clipped_and_reported():
    with Scene(config=config()) as s:
        s.insert()
        st = s.step(cmd(0, [5.0, -2.0, 1.0]))
        assert st.flags[1] & wire.CLIPPED
        assert st.speed[1] == 0.0
        assert s.sim.vehicle.getSpeed(s.ids[1]) == 0.0
        assert not st.flags[0] & wire.CLIPPED


def test_collisions_are_reported_not_fatal():
    with Scene(config=config()) as s:
        s.insert()
        seen = False
        for k in range(6):
            st = s.step(cmd(k, [0.0, 4.0, 0.0]))  # p1 drives into the stopped leader
            seen |= bool(st.flags[1] & wire.COLLIDED) or bool(st.flags[0] & wire.COLLIDED)
        assert seen


def test_lockstep_is_enforced():
    with Scene(config=config()) as s:
        s.insert()
        with pytest.raises(SceneError, match="lockstep"):
            s.step(cmd(3, [1.0, 1.0, 1.0]))


def test_bridge_options_cannot_be_overridden():
    with pytest.raises(SceneError, match="--step-length"):
        Scene(config=config(options=["--step-length", "0.1"]))


def test_the_traci_path_of_the_gui_gives_the_same_states():
    """``--gui`` drives sumo-gui through TraCI, which needs a display; the same TraCI code path
    runs here against headless ``sumo``, and its states equal libsumo's to the bit."""
    speeds = [[10.0 + 0.37 * k, 9.5 + 0.31 * k, -0.5 + 0.3 * k] for k in range(20)]

    def states(traci):
        out = []
        with Scene(config=config(), traci=traci) as s:
            out.append(s.insert().encode())
            for k, v in enumerate(speeds):
                out.append(s.step(cmd(k, v)).encode())
        return out

    a, b = states(False), states(True)
    assert len(a) == 21
    assert a == b
    # Not vacuous: the negative command was clipped and reported.
    assert wire.State.decode(a[1]).flags[2] & wire.CLIPPED


def test_a_route_that_does_not_connect_is_a_scene_error():
    with pytest.raises(SceneError, match="sumo.route"), Scene(config=config(route=["road", "road"])) as s:
        s.insert()
