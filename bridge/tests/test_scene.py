"""The SUMO side against a real, headless SUMO from the pip package: the straight road
realises commanded speeds exactly, and the bridge reports what differs from the model."""

import dataclasses
import math
from itertools import pairwise
from pathlib import Path

import pytest

from platoon_bridge import contract, wire
from platoon_bridge.config import Member
from platoon_bridge.scene import Scene, SceneConfig, SceneError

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


LANE_END = str(ROOT / "sumo_scenarios" / "checks" / "lane-end" / "lane-end.net.xml")
RAMP = "sumo:tools/game/ramp/ramp.net.xml"
RAMP_ROUTE = ["gneE2", "offramp", "gneE3", "gneE7", "gneE8", "gneE11"]


def test_the_lane_plan_names_the_lane_that_ends_and_the_fix():
    """The pure rule, on a road that narrows (the same as the Rust scenario reader's)."""
    from platoon_bridge.lanes import lane_plan

    lanes = {"a": [0, 1], "b": [0, 1], "c": [0]}
    links = {("a", 0, "b"): [0], ("a", 1, "b"): [1], ("b", 0, "c"): [0]}

    def plan(route, lane):
        def to(a, i, b):
            return links.get((a, i, b), [])

        return lane_plan(route, lane, lanes.__getitem__, to, lambda e: len(lanes[e]))

    assert plan(["a", "b", "c"], 0) is None
    field, msg = plan(["a", "b", "c"], 1)
    assert field == "sumo.route"
    assert 'lane "b_1" of edge "b" has no connection to edge "c"' in msg and "a_1 -> b_1" in msg
    assert 'choose depart_lane = 0, or set sumo.lane_changes = "strategic"' in msg
    assert plan(["a", "b"], 1) is None
    assert plan(["a", "b"], 2)[0] == "sumo.depart_lane"


def test_a_lane_that_ends_is_refused_before_the_run_or_reported_when_sumo_stops_a_member_there():
    """On the committed narrowing road: lanes off from lane 1 is a scene error naming the lane.
    With strategic changes, p1 moves to lane 0 at once (flagged), and then rides beside p0 so
    that p0 cannot change in time: SUMO stops p0 at the end of its lane. The first step where a
    member's displacement differs from its command carries that member's ``lane_end`` event,
    before any collision."""
    members = [Member(vid=f"p{i}", length=5.0, min_gap=2.0) for i in range(3)]
    base = {"net": LANE_END, "route": ["e1", "e2", "e3"], "members": members}
    base |= {"depart_pos": 300.0, "depart_lane": 1}
    ends = 'lane "e2_1" of edge "e2" has no connection to edge "e3"'
    with pytest.raises(SceneError, match=ends), Scene(config=config(**base)) as s:
        s.insert()
    lane_end = wire.with_motion(0, contract.MOTION["lane_end"]) & wire.MOTION_MASK
    with Scene(config=config(**base, lane_changes="strategic", step_length=1.0)) as s:
        st = s.insert()
        first, changed, collided = None, set(), None
        for k in range(1, 75):
            before = list(st.position)
            st = s.step(cmd(k - 1, [15.0] * 3))
            changed |= {i for i in range(3) if st.flags[i] & wire.LANE_CHANGED}
            if collided is None and any(f & wire.COLLIDED for f in st.flags):
                collided = k
            off = [i for i in range(3) if abs(st.position[i] - before[i] - 15.0) > 1e-9]
            if off and first is None:
                first = k
                kinds = [st.flags[i] & wire.MOTION_MASK for i in off]
                assert kinds == [lane_end] * len(off), (k, list(st.flags))
        assert first is not None, "SUMO stopped nobody"
        assert collided is None or collided > first
        assert 1 in changed


def test_the_gap_shortcut_without_traffic_is_the_leader_chain_gap():
    """Without background traffic the bridge computes a gap from route positions instead of
    SUMO's leader chain; on the ramp network from the SUMO package (junctions, lanes of
    different lengths) the two agree wherever the chain finds the predecessor, and the fast
    path reports speeds that the displacement confirms."""
    members = [Member(vid=f"p{i}", length=5.0, min_gap=2.0) for i in range(4)]
    c = config(net=RAMP, route=RAMP_ROUTE, members=members, depart_pos=300.0, depart_lane=1, step_length=1.0)
    with Scene(config=c) as s:
        st = s.insert()
        found = 0
        for k in range(100):
            before = list(st.position)
            st = s.step(cmd(k, [14.0] * 4))
            for i in range(1, 4):
                chain, between = s._gap_to(members[i].vid, members[i - 1].vid)
                if math.isfinite(chain):
                    found += 1
                    assert st.gap[i] == pytest.approx(chain, abs=1e-6), (k, i)
                    assert between == 0
            for i in range(4):
                assert st.speed[i] == s.sim.vehicle.getSpeed(members[i].vid) == 14.0
                assert st.position[i] - before[i] == pytest.approx(14.0, abs=1e-9)
        assert found >= 0.9 * 300


def test_the_world_geometry_is_reported_only_when_asked_and_lies_on_the_lanes():
    """With ``world`` the states are of wire version 2: every member's footprint centre lies on
    the centre line of a lane the geometry message lists (junction lanes included, on the ramp
    network's junctions), and its heading is SUMO's angle; the straight net has no
    geo-reference, so longitude and latitude stay NaN. Without ``world`` the states are of
    version 1, as before."""
    members = [Member(vid=f"p{i}", length=5.0, min_gap=2.0) for i in range(4)]
    c = config(net=RAMP, route=RAMP_ROUTE, members=members, depart_pos=300.0, depart_lane=1, step_length=1.0)
    with Scene(config=dataclasses.replace(c, world=True)) as s:
        st = s.insert()
        geometry = s.geometry()
        shapes = {lane["id"]: lane["shape"] for lane in geometry["lanes"]}
        assert geometry["length"] == [5.0] * 4 and len(geometry["width"]) == 4
        assert any(lane.startswith(":") for lane in shapes), "junction lanes are part of the road"
        used = set()
        for k in range(100):
            st = s.step(cmd(k, [14.0] * 4))
            raw = st.encode()
            assert wire.State.decode(raw).x == st.x and raw[4] == 2  # version 2 on the wire
            for i, m in enumerate(members):
                lane = s.sim.vehicle.getLaneID(m.vid)
                used.add(lane)
                assert lane in shapes, lane
                pts = shapes[lane]
                d = min(_segment_distance(st.x[i], st.y[i], a, b) for a, b in pairwise(pts))
                assert d < 1e-6, (k, i, lane, d)
                assert st.heading[i] == pytest.approx(math.radians(90 - s.sim.vehicle.getAngle(m.vid)))
                assert math.isnan(st.lon[i]) and math.isnan(st.lat[i])
        assert any(lane.startswith(":") for lane in used), "the run crosses a junction"
    with Scene(config=c) as s:
        st = s.insert()
        assert st.encode()[4] == 1 and len(st.x) == 0


def _segment_distance(x, y, a, b):
    (ax, ay), (bx, by) = a, b
    dx, dy = bx - ax, by - ay
    t = 0.0 if dx == dy == 0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)))
    return math.hypot(x - (ax + t * dx), y - (ay + t * dy))


def test_reload_runs_the_same_scene_again_in_the_same_sumo():
    """``reload`` (``load`` in the running SUMO, as an ensemble that reuses one SUMO does) gives
    a run identical to the first: the same insertion and the same states under the same
    commands."""

    def run(s):
        states = [s.insert()]
        for k in range(20):
            states.append(s.step(cmd(k, [10.0 + k, 9.0 + k, 8.0 + k])))

        def same(a):  # NaN (the leader's gap) compares equal to itself here
            return [None if math.isnan(v) else v for v in a]

        return [(list(st.position), list(st.speed), same(st.gap), bytes(st.flags)) for st in states]

    with Scene(config=config()) as s:
        first = run(s)
        s.reload()
        assert s.seq == 0 and s.sim.simulation.getTime() == 0.0
        assert run(s) == first
