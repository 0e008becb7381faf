"""The SUMO side of one co-simulation run, through libsumo (headless) or TraCI (``sumo-gui``).

A :class:`Scene` loads the network, background traffic and additional files, inserts the
platoon at rest with the configured lengths and standstill gaps, disables lane changes for
its members (or allows strategic ones only, ``lane_changes = "strategic"``), applies speed
commands every step and reports each member's route position (odometer plus start offset),
speed, gap to the predecessor, the number of vehicles between them, and what SUMO did that
was not commanded: collisions, teleports, clipped commands, lane changes, and why a member's
motion differs from its command (a lane end, an emergency stop, a vehicle-type limit, a red
light, a vehicle ahead, the end of the route), from libsumo's own reports. It also reports the
world geometry: every member's network position and heading each step (and its longitude and
latitude, by SUMO's own projection, where the net is geo-referenced), and once per run the
lane shapes of the route, the members' sizes and the net's geo-reference (:meth:`geometry`). It computes no
command itself; the controller checks every member's realised displacement against ``v Ts``
and marks any difference the bridge gave no cause for.

Timing (measured, docs/research/cosim-notes.md): vehicles added with ``vehicle.add`` enter
at the next ``simulationStep`` and do not move in it, so the state after that step is k = 0.
A speed set with ``setSpeed(v)`` is realised in the next step exactly, ``x(k+1) = x(k) + v Ts``,
with speed mode 0 and the default Euler update. Any negative ``setSpeed`` hands the vehicle
back to SUMO, so the bridge clips negative commands to 0 itself and reports them.
"""

from __future__ import annotations

import math
import operator
import os
from array import array
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from itertools import pairwise
from typing import Any, Self

import numpy as np
import sumo  # first: it points SUMO_HOME at the package with bin/

from . import contract, plexe, wire
from .config import SceneConfig
from .flat import all_nonnegative, gaps_ahead, route_positions
from .lanes import lane_plan
from .nets import geo_reference, sumo_binary
from .ns3channel import Medium, Ns3Unavailable, attach, placement
from .phases import Phases
from .tiles import prefixed

# Options the bridge sets itself; a scene's extra options must not repeat them.
BRIDGE_OPTIONS = contract.BRIDGE_SUMO_OPTIONS
# Speed mode with limits: max accel (2), max decel (4), right of way (8) and red lights (16),
# but not the car-following safe speed (1), so the controller's behaviour shows.
RESPECT_LIMITS_SPEED_MODE = 30
BIG = 1e3  # accel / decel / maxSpeed of the exact vehicle type
# Lane change modes: none, or strategic changes only (to follow the route), no cooperative,
# speed-gain or keep-right changes.
LANE_CHANGE_MODE = {"off": 0, "strategic": 1}
# Why a member's motion differs from its command (bits 5-7 of its flags).
MOTION = contract.MOTION
# A red light or a vehicle ahead this close [m], beyond the braking distance, is the cause.
CAUSE_RANGE_M = 30.0
LEADER_SEARCH_M = 2000.0
MAX_BETWEEN = 64


@dataclass(frozen=True)
class StepEvents:
    """libsumo's reports of the last step that concern every vehicle."""

    time: float
    collided: frozenset[str]
    teleported: frozenset[str]
    emergency: tuple[str, ...]
    arrived: tuple[str, ...]

    @classmethod
    def of(cls, sim: Any) -> StepEvents:
        s = sim.simulation
        return cls(
            time=s.getTime(),
            collided=frozenset(s.getCollidingVehiclesIDList()),
            teleported=frozenset(s.getStartingTeleportIDList()),
            emergency=tuple(s.getEmergencyStoppingVehiclesIDList()),
            arrived=tuple(s.getArrivedIDList()),
        )


class SceneError(RuntimeError):
    """The scene cannot be run as configured."""


def resolve(path: str) -> str:
    """A scene file: ``sumo:<path>`` is a file inside the installed SUMO package."""
    if path.startswith("sumo:"):
        full = os.path.join(sumo.SUMO_HOME, path[len("sumo:") :])
    else:
        full = path
    if not os.path.isfile(full):
        raise SceneError(f"scene file not found: {full}")
    return full


def _sumo_command(
    config: SceneConfig, *, gui: bool, net: str, routes: list[str], additional: list[str]
) -> list[str]:
    """The SUMO command line of a scene: the bridge's own options, the files, the scene's options."""
    for opt in config.options:
        if opt.split("=")[0] in BRIDGE_OPTIONS:
            raise SceneError(f"SUMO option {opt} is set by the bridge itself")
    if config.lane_changes not in LANE_CHANGE_MODE:
        raise SceneError(f"sumo.lane_changes: {config.lane_changes!r}: expected 'off' or 'strategic'")
    cmd = [
        sumo_binary("sumo-gui" if gui else "sumo"),
        "-n",
        net,
        "--step-length",
        repr(config.step_length),
        "--seed",
        str(config.seed),
        "--time-to-teleport",
        "-1",
        "--collision.action",
        "warn",
        "--no-step-log",
        "true",
    ]
    if config.plexe is not None:
        # The followers' CC vehicle type, with the scene's limits (the CC engine's caps).
        v, gaps = config.vtype, {m.min_gap for m in config.members[1:]}
        if len(gaps) != 1:
            raise SceneError("sumo.actuator = plexe: the followers need one minimum gap")
        additional = [
            *additional,
            plexe.vtype_file(
                v.get("accel", 2.6),
                v.get("decel", 4.5),
                v.get("max_speed", 50.0),
                gaps.pop(),
                {k: x for f in config.plexe for k, x in f.vtype},
            ),
        ]
    if routes:
        cmd += ["-r", ",".join(routes)]
    if additional:
        cmd += ["-a", ",".join(additional)]
    if gui:
        cmd += ["--start", "true", "--quit-on-end", "true"]
    return cmd + list(config.options)


def medium(config: SceneConfig, runs: list[int], members: int) -> Medium:
    """The ns-3 channels of a SUMO's runs (:mod:`.ns3channel`): on SUMO's CC model, each
    follower's links are its preset's senders (the relay's bit order), else its predecessor.
    ns-3 missing is a scene that cannot run, with what to do."""
    assert config.channel is not None
    links = None if config.plexe is None else [[]] + [list(f.links) for f in config.plexe]
    try:
        return Medium(config.channel, runs, members, config.step_length, links)
    except Ns3Unavailable as e:
        raise SceneError(str(e)) from None


class _Simulation:
    """A SUMO this object started (``self.sim``) and closes, once, also as a context manager."""

    sim: Any
    _closed: bool

    def close(self) -> None:
        medium = getattr(self, "medium", None)
        if medium is not None:
            self.medium = None
            medium.close()
        if not self._closed:
            self._closed = True
            self.sim.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Scene(_Simulation):
    """One SUMO run of a platoon; or, in a batch (:class:`Batch`), one copy of the scene in a
    SUMO that several runs share."""

    def __init__(
        self,
        *,
        config: SceneConfig,
        gui: bool = False,
        run: int = 0,
        traci: bool = False,
        shared: tuple[object, str] | None = None,
    ) -> None:
        """``gui`` runs ``sumo-gui`` through TraCI; ``traci`` runs headless ``sumo`` through
        TraCI's socket instead of in-process libsumo (the benchmark's baseline loops).
        ``shared = (sim, prefix)``: the copy of prefix ``prefix`` in a SUMO already running
        (a batch's), whose ids all carry the prefix."""
        self.config = config
        self.run = run
        self.phases = Phases()
        self.prefix = shared[1] if shared else ""
        p = self.prefix
        self.ids = [p + m.vid for m in config.members]
        self.route = [prefixed(p, e) for e in config.route]
        self.vtype = p + "platoon"
        self.lengths = [m.length for m in config.members]
        self._lengths = np.array(self.lengths, dtype=float)
        self._offsets = np.zeros(len(self.ids))  # the start offsets, set by inserted()
        # Background traffic can come between members (state() reads the leader chain then).
        self.traffic = bool(config.routes or config.additional)
        # How many vehicles SUMO has when every member is there and nothing else is.
        self.population = len(self.ids)
        self.present_now: set[str] | None = None
        self.count_now: int | None = None
        self.events_now: StepEvents | None = None
        self._new_run()
        self.medium: Medium | None = None
        if shared:
            self.sim = shared[0]
            self._cmd: list[str] = []
            self._closed = True  # the batch closes its SUMO
            self.geo = None
            return
        if gui or traci:
            import traci as sim  # sumo-gui needs a socket; the API is the same
        else:
            import libsumo as sim
        self.sim = sim
        self._cmd = _sumo_command(
            config,
            gui=gui,
            net=resolve(config.net),
            routes=[resolve(r) for r in config.routes],
            additional=[resolve(a) for a in config.additional],
        )
        self.sim.start(self._cmd)
        self._closed = False
        self.geo = geo_reference(resolve(config.net))
        if config.channel is not None:
            self.medium = medium(config, [run], len(self.ids))

    def reload(self) -> None:
        """The same scene again in the running SUMO (``load``, as TraCI ensembles reuse one
        SUMO), ready for :meth:`insert`."""
        self.sim.load(self._cmd[1:])
        self._new_run()

    def _new_run(self) -> None:
        """The per-run state, before :meth:`insert`."""
        self.start_offset = [0.0] * len(self.ids)
        self.clipped = bytearray(len(self.ids))
        self.commanded: list[float] = [math.nan] * len(self.ids)
        self.left_to_sumo: set[int] = set()  # members whose last command was NaN
        self.speed_before = array("d", bytes(8 * len(self.ids)))  # the speeds of the last state
        self.emergency: tuple[str, ...] = ()  # SUMO's emergency stops in the last step
        self.arrived: set[str] = set()  # members that reached the end of the route
        self.lane_changed = bytearray(len(self.ids))
        self.lane = [""] * len(self.ids)
        self._next_lanes: dict[str, set[str]] = {}
        self._lane_ends: dict[tuple[str, str], bool] = {}
        self.seq = 0
        self.relay: plexe.Relay | None = None

    def insert(self) -> wire.State:
        """Warms up until ``begin``, inserts the platoon at rest and returns the state k = 0."""
        self.warm_up()
        self.add()
        self.sim.simulationStep()
        return self._with_links(self._after_step(self.inserted), timed=False)

    def _with_links(self, state: wire.State, *, timed: bool = True) -> wire.State:
        """``state`` with this run's link outcomes of the step, where the bridge runs the
        channel (ns-3): one beacon round at the members' positions now (timed as the step's
        ``channel`` phase)."""
        if self.medium is None:
            return state
        (r,) = self.medium.run_round([placement(self, state)])
        attach(state, r)
        if timed:
            self.phases.lap("channel")
        return state

    def warm_up(self) -> None:
        """SUMO's time up to ``begin``, the background traffic on its way."""
        sim = self.sim
        while sim.simulation.getTime() + 1e-9 < self.config.begin:
            sim.simulationStep()

    def add(self) -> None:
        """Adds the platoon at rest: it enters at the next step."""
        sim, c = self.sim, self.config
        self._check_route(c.route)
        route_id, vtype = self.prefix + "platoon_route", self.vtype
        sim.route.add(route_id, self.route)
        sim.vehicletype.copy("DEFAULT_VEHTYPE", vtype)
        sim.vehicletype.setMinGap(vtype, 0.0)  # insertion and getLeader use the real gaps
        if c.respect_limits:
            sim.vehicletype.setAccel(vtype, c.vtype.get("accel", 2.6))
            sim.vehicletype.setDecel(vtype, c.vtype.get("decel", 4.5))
            sim.vehicletype.setMaxSpeed(vtype, c.vtype.get("max_speed", 50.0))
        else:
            for setter in (
                sim.vehicletype.setAccel,
                sim.vehicletype.setDecel,
                sim.vehicletype.setEmergencyDecel,
                sim.vehicletype.setMaxSpeed,
            ):
                setter(vtype, BIG)
        pos = c.depart_pos
        for i, (m, vid) in enumerate(zip(c.members, self.ids)):
            if i:
                prev = c.members[i - 1]
                pos -= prev.length + (m.min_gap if m.start_gap is None else m.start_gap)
            if pos < 0:
                raise SceneError(f"{m.vid} would start {-pos:.1f} m before the route: increase depart_pos")
            self.start_offset[i] = pos
            sim.vehicle.add(
                vid,
                route_id,
                typeID=plexe.VTYPE if (i and c.plexe is not None) else vtype,
                depart="now",
                departLane=str(c.depart_lane),
                departPos=repr(pos),
                departSpeed=repr(c.depart_speed),
            )
            sim.vehicle.setLength(vid, m.length)
            sim.vehicle.setLaneChangeMode(vid, LANE_CHANGE_MODE[c.lane_changes])
            if (i == 0 and c.leader_driven_by_sumo) or (i and c.plexe is not None):
                continue  # SUMO drives it (the CC model: its own speed mode and caps)
            sim.vehicle.setSpeedMode(vid, RESPECT_LIMITS_SPEED_MODE if c.respect_limits else 0)

    def inserted(self) -> wire.State:
        """After the step that inserted the platoon: the state k = 0."""
        sim, c = self.sim, self.config
        pending = [v for v in self.ids if v in set(sim.simulation.getPendingVehicles())]
        if pending:
            names = ", ".join(v[len(self.prefix) :] for v in pending)
            raise SceneError(f"SUMO could not insert {names}: the route start is blocked")
        self.seq = 0
        self._offsets = np.array(self.start_offset, dtype=float)
        # At rest or cruising at the insertion speed; the leader driven by SUMO has no
        # commanded speed.
        self.commanded = [
            math.nan if (i == 0 and c.leader_driven_by_sumo) else c.depart_speed for i in range(len(self.ids))
        ]
        self.left_to_sumo = {0} if c.leader_driven_by_sumo else set()
        if c.plexe is not None:
            # SUMO's CC model drives the followers: no commanded speed, their own.
            self.commanded[1:] = [math.nan] * (len(self.ids) - 1)
            self.left_to_sumo |= set(range(1, len(self.ids)))
            self.relay = plexe.Relay(sim, self.ids, c.plexe, c.vtype)
            self.relay.set_up(c.step_length)
        if c.lane_changes != "off":
            self.lane = [sim.vehicle.getLaneID(v) for v in self.ids]
        return self.state()

    def _check_route(self, route: list[str]) -> None:
        """The route against the loaded network: every edge in it, each leading to the next.
        (The controller checks local networks when it reads the scenario; this also covers
        networks from the SUMO package, ``sumo:`` paths.)"""
        edges = set(self.sim.edge.getIDList())
        p = self.prefix
        for e in route:
            if prefixed(p, e) not in edges:
                raise SceneError(f"sumo.route: edge {e!r} is not in the net {self.config.net}")
        for a, b in pairwise(route):
            found = self.sim.simulation.findRoute(prefixed(p, a), prefixed(p, b))
            if tuple(found.edges) != (prefixed(p, a), prefixed(p, b)):
                raise SceneError(
                    f"sumo.route: the route is not connected: no connection from edge {a!r} to edge {b!r}"
                    f" in the net {self.config.net}"
                )
        if self.config.lane_changes == "off":
            lanes, n = self.sim.lane, self.sim.edge.getLaneNumber

            def usable(e: str) -> list[int]:
                out, e = [], prefixed(p, e)
                for i in range(n(e)):
                    allowed, disallowed = lanes.getAllowed(f"{e}_{i}"), lanes.getDisallowed(f"{e}_{i}")
                    if ("passenger" in allowed) if allowed else ("passenger" not in disallowed):
                        out.append(i)
                return out

            def links(a: str, i: int, b: str) -> list[int]:
                to = [t[0].rsplit("_", 1) for t in lanes.getLinks(f"{prefixed(p, a)}_{i}")]
                return [int(t[1]) for t in to if t[0] == prefixed(p, b)]

            bad = lane_plan(route, self.config.depart_lane, usable, links, lambda e: n(prefixed(p, e)))
            if bad:
                raise SceneError(f"{bad[0]}: {bad[1]}")

    def state(self) -> wire.State:
        """The state after the last step.

        Two shortcuts keep a step cheap for long platoons, both exact: without background
        traffic (no route or additional files) nothing can come between two members, so the
        gap is the difference of their route positions minus the predecessor's length, with
        nobody between; and with the limits off a member's speed is the commanded one, which
        SUMO realises exactly (speed mode 0, the exact vehicle type). Otherwise the gap comes
        from the leader chain and the speed from SUMO."""
        sim = self.sim
        veh = sim.vehicle
        events = self._events()
        collided, teleported = events.collided, events.teleported
        n = len(self.ids)
        if (
            self._all_present()
            and not collided
            and not teleported
            and not self.emergency
            and not self.config.respect_limits
        ):
            return self._state_fast()
        present = self._present()
        position, speed, gap = (
            array("d", [math.nan] * n),
            array("d", [math.nan] * n),
            array("d", [math.nan] * n),
        )
        between, flags = array("I", [0] * n), bytearray(n)
        world = {name: array("d", [math.nan]) * n for name in wire.WORLD} if self.config.world else {}
        get_distance, get_speed = veh.getDistance, veh.getSpeed
        offset, commanded, clipped, lengths = self.start_offset, self.commanded, self.clipped, self.lengths
        emergency = set(self.emergency)
        for i, vid in enumerate(self.ids):
            f = clipped[i] | self.lane_changed[i]
            if collided and vid in collided:
                f |= wire.COLLIDED
            if teleported and vid in teleported:
                f |= wire.TELEPORTED
            if vid not in present:
                f |= wire.MISSING
                if vid in self.arrived:
                    f = wire.with_motion(f, MOTION["left_network"])
                flags[i] = f
                continue
            position[i] = offset[i] + get_distance(vid)
            if self.config.world:
                self._world_at(world, i, vid)
            # Read back, never assumed: SUMO may have changed it.
            speed[i] = v = get_speed(vid)
            want = commanded[i]
            if vid in emergency:
                if self._at_lane_end(vid):
                    kind = "lane_end"
                elif self._red_light_within(vid, CAUSE_RANGE_M + v * self.config.step_length):
                    kind = "red_light"  # braked harder than the type's decel for a light
                else:
                    kind = "emergency_stop"
                f = wire.with_motion(f, MOTION[kind])
            elif not math.isnan(want) and abs(v - want) > 1e-9:
                f = wire.with_motion(f, MOTION[self._why_slowed(vid, i, want, v)])
            if i > 0:
                if self.traffic:
                    gap[i], between[i] = self._gap_to(vid, self.ids[i - 1])
                else:
                    gap[i] = position[i - 1] - position[i] - lengths[i - 1]
            flags[i] = f
        self.speed_before = speed
        return wire.State(
            seq=self.seq,
            run=self.run,
            time=self._events().time,
            position=position,
            speed=speed,
            gap=gap,
            between=between,
            flags=flags,
            **world,
        )

    def _world_at(self, world: dict[str, array], i: int, vid: str) -> None:
        """Member ``i``'s world geometry into ``world``: the centre of its footprint on its lane
        (the lane's shape at half a length behind the front, so on curves and in junctions too
        it lies on the lane), its heading (SUMO's angle, back to front) and, on geo-referenced
        nets, the centre's longitude and latitude by SUMO's own projection."""
        sim = self.sim
        lane = sim.vehicle.getLaneID(vid)
        edge, index = lane.rsplit("_", 1)
        back = max(0.0, sim.vehicle.getLanePosition(vid) - 0.5 * self.lengths[i])
        x, y = sim.simulation.convert2D(edge, back, int(index))
        world["x"][i], world["y"][i] = x, y
        world["heading"][i] = math.radians(90.0 - sim.vehicle.getAngle(vid))
        if self.geo is not None:
            world["lon"][i], world["lat"][i] = sim.simulation.convertGeo(x, y)

    def _world(self) -> dict[str, array]:
        """:meth:`_world_at` for every member, all present (the fast path)."""
        world = {name: array("d", [math.nan]) * len(self.ids) for name in wire.WORLD}
        for i, vid in enumerate(self.ids):
            self._world_at(world, i, vid)
        return world

    def geometry(self) -> dict[str, Any]:
        """The road and the platoon for the recording's views (``wire.geometry_key``): every
        lane of the route's edges and the junction lanes between them (centre line and width),
        the members' length and width, and the net's geo-reference (or ``None``)."""
        lane = self.sim.lane
        route = self.route
        ids: list[str] = []
        for a, b in zip(route, [*route[1:], None]):
            own = [f"{a}_{i}" for i in range(self.sim.edge.getLaneNumber(a))]
            ids += own
            if b is None:
                continue
            for lid in own:
                for link in lane.getLinks(lid):
                    to, via = link[0], link[4]
                    if via and lane.getEdgeID(to) == b and via not in ids:
                        ids.append(via)
        return {
            "lanes": [{"id": i, "width": lane.getWidth(i), "shape": lane.getShape(i)} for i in ids],
            "length": list(self.lengths),
            "width": [self.sim.vehicle.getWidth(v) for v in self.ids],
            "geo": self.geo,
        }

    def _at_lane_end(self, vid: str) -> bool:
        """Whether ``vid``'s lane has no connection to the next edge of its route."""
        veh = self.sim.vehicle
        lane, route, at = veh.getLaneID(vid), veh.getRoute(vid), veh.getRouteIndex(vid)
        if lane.startswith(":") or at + 1 >= len(route):
            return False
        key = (lane, route[at + 1])
        if key not in self._lane_ends:
            nxt = route[at + 1]
            to = (t[0].rsplit("_", 1)[0] for t in self.sim.lane.getLinks(lane))
            self._lane_ends[key] = nxt not in to
        return self._lane_ends[key]

    def _why_slowed(self, vid: str, i: int, want: float, v: float) -> str:
        """Why SUMO drove member ``i`` at ``v`` instead of the commanded ``want``, from what
        libsumo reports, in this order: a red or yellow light close enough to brake for; the
        vehicle type's limits (the speed changed by exactly ``accel Ts`` or ``-decel Ts``, or
        ``v`` is the top speed); a vehicle ahead close enough to brake for, or right of way at
        a junction; otherwise no known cause."""
        c, ts = self.config, self.config.step_length
        veh = self.sim.vehicle
        accel, decel, top = BIG, BIG, BIG
        if c.respect_limits:
            accel, decel = c.vtype.get("accel", 2.6), c.vtype.get("decel", 4.5)
            top = c.vtype.get("max_speed", 50.0)
        reach = want * ts + want * want / (2.0 * decel) + CAUSE_RANGE_M
        if v < want and self._red_light_within(vid, reach):
            return "red_light"
        dv = v - self.speed_before[i]
        tol = 1e-6 * max(1.0, accel, decel)
        at_top = want > top and abs(v - top) <= 1e-9
        if abs(dv - accel * ts) <= tol or abs(dv + decel * ts) <= tol or at_top:
            return "vtype_limit"
        if v < want:
            ahead = veh.getLeader(vid, reach)
            if (ahead and ahead[0] and ahead[1] <= reach) or self._yields_within(vid, reach):
                return "vehicle_ahead"
        return "not_realised"

    def _yields_within(self, vid: str, reach: float) -> bool:
        """Whether ``vid`` is within ``reach`` of a junction where it has no right of way."""
        veh = self.sim.vehicle
        lane = veh.getLaneID(vid)
        if self.sim.lane.getLength(lane) - veh.getLanePosition(vid) > reach:
            return False
        links = veh.getNextLinks(vid)
        return bool(links) and not (links[0][2] and links[0][3])  # hasPriority, isOpen

    def _red_light_within(self, vid: str, reach: float) -> bool:
        tls = self.sim.vehicle.getNextTLS(vid)
        return bool(tls) and tls[0][2] <= reach and tls[0][3] in "rRyYu"

    def _all_present(self) -> bool:
        """Without background traffic, every member is there when SUMO counts them all."""
        if self.traffic:
            return False
        # libsumo lists every vehicle to count them: a batch counts once per step for all copies.
        count = self.sim.vehicle.getIDCount() if self.count_now is None else self.count_now
        return count == self.population

    def _state_fast(self) -> wire.State:
        """:meth:`state` for the common case, whole arrays at a time: no background traffic,
        every member present, no collision or teleport, the limits off."""
        sim, ids, n = self.sim, self.ids, len(self.ids)
        position = route_positions(array("d", map(_raw(sim, "getDistance"), ids)), self._offsets)
        speed = array("d", self.commanded)
        for i in self.left_to_sumo:  # no command: SUMO's own speed
            speed[i] = sim.vehicle.getSpeed(ids[i])
        self.speed_before = speed
        gap = gaps_ahead(position, self._lengths, n)
        return wire.State(
            seq=self.seq,
            run=self.run,
            time=self._events().time,
            position=position,
            speed=speed,
            gap=gap,
            between=array("I", bytes(4 * n)),
            flags=self._flags_fast(),
            **(self._world() if self.config.world else {}),
        )

    def _flags_fast(self) -> bytearray:
        """The flags of the fast path: clipped commands, and lane changes where they may happen."""
        if self.config.lane_changes == "off":
            return bytearray(self.clipped)
        return bytearray(map(operator.or_, self.clipped, self.lane_changed))

    def _gap_to(self, vid: str, pred: str) -> tuple[float, int]:
        """Bumper-to-bumper distance to ``pred`` along the leader chain, and the number of
        vehicles in between; NaN when ``pred`` is not found ahead."""
        sim = self.sim
        cur, acc = vid, 0.0
        for count in range(MAX_BETWEEN):
            res = sim.vehicle.getLeader(cur, LEADER_SEARCH_M)
            if not res or not res[0]:
                return math.nan, count
            lid, g = res
            if lid == pred:
                return acc + g, count
            acc += g + sim.vehicle.getLength(lid)
            cur = lid
        return math.nan, MAX_BETWEEN

    def step(self, command: wire.Command) -> wire.State:
        """Applies the commands of step k and steps SUMO: returns the state k+1, with the
        step's phases timed (:mod:`.phases`)."""
        ph = self.phases
        ph.start()
        self.apply(command)
        ph.lap("apply")
        self.sim.simulationStep()
        ph.lap("step")
        self.events_now = StepEvents.of(self.sim)
        ph.lap("events")
        try:
            state = self.stepped()
        finally:
            self.events_now = None
            ph.lap("read")
        return self._with_links(state)

    def _after_step(self, then: Callable[[], wire.State]) -> wire.State:
        """``then()`` with the step's events asked of SUMO once."""
        self.events_now = StepEvents.of(self.sim)
        try:
            return then()
        finally:
            self.events_now = None

    def _events(self) -> StepEvents:
        """What SUMO reports of the last step (in a batch, asked once for every copy)."""
        return self.events_now if self.events_now is not None else StepEvents.of(self.sim)

    def _present(self) -> set[str]:
        """The vehicles in SUMO now (in a batch, listed once per step for every copy)."""
        if self.present_now is not None:
            return self.present_now
        return set(self.sim.vehicle.getIDList())

    def apply(self, command: wire.Command) -> None:
        """Sets the speeds of command k, for the next SUMO step."""
        if command.seq != self.seq:
            raise SceneError(f"command for step {command.seq} while at step {self.seq}: lockstep broken")
        if len(command.speed) != len(self.ids):
            raise SceneError(f"command for {len(command.speed)} vehicles, the platoon has {len(self.ids)}")
        sim = self.sim
        if self.relay is not None:
            self.relay.deliver(list(command.theta), command.accel)
        present = None if self._all_present() else self._present()
        set_speed, clipped, commanded = _raw(sim, "setSpeed"), self.clipped, self.commanded
        speeds = command.speed
        if present is None and not self.left_to_sumo and all_nonnegative(speeds):
            # The common case, at once: everyone there, every speed a number >= 0 (NaN fails
            # the comparison), nobody left to SUMO before.
            self.clipped[:] = bytes(len(clipped))
            self.commanded = list(speeds)
            deque(map(set_speed, self.ids, speeds), maxlen=0)
            return
        for i, (vid, v) in enumerate(zip(self.ids, speeds)):
            clipped[i] = 0
            if present is not None and vid not in present:
                continue
            if math.isnan(v):
                commanded[i] = math.nan
                self.left_to_sumo.add(i)
                continue  # left to SUMO
            self.left_to_sumo.discard(i)
            if v < 0.0:
                v = 0.0
                clipped[i] = wire.CLIPPED
            commanded[i] = v
            set_speed(vid, v)

    def stepped(self) -> wire.State:
        """After the SUMO step of the last :meth:`apply`: the state k+1."""
        sim = self.sim
        self.seq += 1
        # libsumo's own reports of the step, not its log: emergency stops and arrivals.
        events = self._events()
        self.emergency = events.emergency
        arrived = events.arrived
        if arrived:
            self.arrived.update(v for v in arrived if v in self.ids)
        if self.config.lane_changes != "off":
            self._lane_changes()
        if self.relay is not None:
            for i in self.relay.capped():
                self.clipped[i] = wire.CLIPPED
        if self.config.respect_limits:
            present = self._present()
            for i, vid in enumerate(self.ids):
                want = self.commanded[i]
                if vid in present and not math.isnan(want) and abs(sim.vehicle.getSpeed(vid) - want) > 1e-9:
                    self.clipped[i] = wire.CLIPPED
        return self.state()

    def _lane_changes(self) -> None:
        """Marks the members whose lane is not one the last lane's connections lead to (within
        a few junction-internal lanes): a lane change by SUMO."""
        veh = self.sim.vehicle
        present = self._present()
        for i, vid in enumerate(self.ids):
            self.lane_changed[i] = 0
            if vid not in present:
                continue
            lane, before = veh.getLaneID(vid), self.lane[i]
            if lane != before and before and lane not in self._reachable(before):
                self.lane_changed[i] = wire.LANE_CHANGED
            self.lane[i] = lane

    def _reachable(self, lane: str) -> set[str]:
        """The lanes a vehicle can be on one step after ``lane`` without changing lanes."""
        if lane not in self._next_lanes:
            seen, frontier = {lane}, [lane]
            for _ in range(4):  # a step may cross a junction's internal lanes
                nxt = []
                for cur in frontier:
                    for t in self.sim.lane.getLinks(cur):
                        for to in (t[0], t[4]):
                            if to and to not in seen:
                                seen.add(to)
                                nxt.append(to)
                frontier = nxt
            self._next_lanes[lane] = seen
        return self._next_lanes[lane]


def _raw(sim: Any, name: str) -> Callable:
    """``sim.vehicle.<name>``, as libsumo's compiled function where there is one (the Python
    wrapper around it costs a third of each call, which the per-vehicle loops feel); TraCI's
    method otherwise."""
    raw = getattr(getattr(sim, "_libsumo", None), f"vehicle_{name}", None)
    return raw if raw is not None else getattr(sim.vehicle, name)


def env_for_children() -> dict[str, str]:
    return {**os.environ, "SUMO_HOME": sumo.SUMO_HOME}
