"""Plexe's presets on SUMO's own CC model (``sumo.actuator = "plexe"``, docs/plexe.md).

The followers are vehicles of the car-following model ``CC`` (``MSCFModel_CC``), each running
its preset's controller (``ccac``) with the preset's parameters. The controller process decides,
step by step, which beacons arrive: a command's ``theta[i]`` is a bit mask of follower ``i``'s
links, bit ``b`` for its ``b``-th sender. An arrived beacon is relayed as Plexe's applications do
(``ccpsa`` from the predecessor, ``cclsa`` from the leader; the first follower's one link fills
both); a lost one is not set, so SUMO holds the last one received.

A follower whose controller runs in the controller process (the ``linear`` preset,
``commanded``) gets no beacons: each command's ``accel[i]`` is set as its fixed acceleration
(``ccfa``, ``1:<u>``), which SUMO's CC model applies through its engine lag in place of its own
controller's output.

A beacon carries the sender's speed, acceleration and commanded acceleration ``u``. ``ccsa``
prints them at 6 significant digits (docs/research/plexe-cc.md §6), so the relay reads them at
full precision instead: the speed, acceleration and position from libsumo, and ``u`` from the
first-order engine lag, ``a(k) = α u(k−1) + (1 − α) a(k−1)``, as ``u = (a(k) − (1 − α) a(k−1)) /
α`` (exact while the engine does not clip; a clip is flagged). The leader, commanded by speed,
beacons its acceleration as ``u``.
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import wire

P = "carFollowModel."
VTYPE = "plexe-cc"
# SUMO's ACC (code 1): min(cc, acc), its cruise-control branch bounded by ccAccel (default).
ACC, CC_ACCEL = 1, 1.5
# SUMO's active-controller code of CONSENSUS, which takes every beacon through ``ccvd``.
CONSENSUS = 5


@dataclass(frozen=True)
class PlexeFollower:
    controller: int
    parameters: list[tuple[str, float]]
    engine_lag: float
    links: list[int]
    # Vehicle-type attributes no TraCI key sets (ACC's lambda), one type for the followers.
    vtype: list[tuple[str, float]]
    # Its controller runs in the controller process: commanded through ``ccfa``.
    commanded: bool = False

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> PlexeFollower:
        return cls(
            controller=int(d["controller"]),
            parameters=[(str(k), float(v)) for k, v in d["parameters"]],
            engine_lag=float(d["engine_lag"]),
            links=[int(x) for x in d["links"]],
            vtype=[(str(k), float(v)) for k, v in d.get("vtype", [])],
            commanded=bool(d.get("commanded", False)),
        )


def vtype_file(
    accel: float, decel: float, max_speed: float, min_gap: float, extra: dict[str, float] | None = None
) -> str:
    """An additional file with the followers' CC vehicle type (its limits are the CC engine's
    and SUMO's caps; ``extra``, attributes such as ACC's ``lambda``); content-addressed in the
    temporary folder, so a reload finds it."""
    more = "".join(f' {k}="{v!r}"' for k, v in sorted((extra or {}).items()))
    text = (
        "<additional>\n"
        f'  <vType id="{VTYPE}" carFollowModel="CC" accel="{accel!r}" decel="{decel!r}"'
        f' maxSpeed="{max_speed!r}" minGap="{min_gap!r}" speedFactor="1" speedDev="0"'
        f' lanesCount="1"{more}/>\n'
        "</additional>\n"
    )
    name = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = Path(tempfile.gettempdir()) / f"platoon-plexe-{name}.add.xml"
    if not path.exists() or path.read_text() != text:
        tmp = path.with_suffix(f".{id(text)}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return str(path)


class Relay:
    """One run's CC followers: their set-up after insertion, the beacons of each step, and the
    steps where SUMO's caps bound them (where the linear model stops)."""

    def __init__(
        self, sim: Any, ids: list[str], followers: list[PlexeFollower], vtype: dict[str, float]
    ) -> None:
        self.sim, self.ids, self.followers = sim, ids, followers
        self.dt = 0.0
        self.alpha = [0.0] * len(followers)
        # Every member's acceleration at the last state (for u), and the caps.
        self.acc = [0.0] * len(ids)
        self.accel = float(vtype.get("accel", 2.6))
        self.decel = float(vtype.get("decel", 4.5))
        self.max_speed = float(vtype.get("max_speed", 50.0))

    def set_up(self, dt: float) -> None:
        """After the insertion step: every follower's controller, its parameters (each read
        back where SUMO can: an unknown key is ignored silently), its engine lag and desired
        speed; then every beacon once (a platoon formed in motion has exchanged them)."""
        sim, self.dt = self.sim, dt
        for i, f in enumerate(self.followers):
            vid = self.ids[i + 1]
            self.alpha[i] = dt / (f.engine_lag + dt)
            sets = [("cctau", f.engine_lag), *f.parameters]
            for key, value in sets:
                sim.vehicle.setParameter(vid, P + key, repr(value))
            sim.vehicle.setParameter(vid, P + "ccds", repr(self.max_speed))
            if f.controller == CONSENSUS:
                # Its index in the platoon and the platoon's size (it waits for every member).
                sim.vehicle.setParameter(vid, P + "ccvp", str(i + 1))
                sim.vehicle.setParameter(vid, P + "ccps", str(len(self.ids)))
            sim.vehicle.setParameter(vid, P + "ccac", str(f.controller))
            for key, want in (("ccac", float(f.controller)), ("ccds", self.max_speed)):
                got = float(sim.vehicle.getParameter(vid, P + key))
                if got != want:
                    raise RuntimeError(f"{vid}: SUMO's CC model holds {key} = {got}, not {want}")
        self.acc = [sim.vehicle.getAcceleration(v) for v in self.ids]
        self.deliver([1] + [(1 << len(f.links)) - 1 for f in self.followers], initial=True)
        # CONSENSUS commands nothing until it holds data of every other member: their beacons
        # once (only the links' enter its law, the leader's and the predecessor's).
        for i, f in enumerate(self.followers):
            if f.controller == CONSENSUS:
                for j in range(len(self.ids)):
                    if j != i + 1 and j not in f.links:
                        sim.vehicle.setParameter(self.ids[i + 1], P + "ccvd", self._beacon(j, True))

    def _beacon(self, j: int, consensus: bool = False) -> str:
        """Member ``j``'s beacon now, as ``ccpsa``/``cclsa`` take it,
        ``speed:acc:x:y:time:u:vx:vy:angle``, or as CONSENSUS's ``ccvd`` does,
        ``index:speed:acc:x:y:time:length:u:vx:vy:angle``; at full precision."""
        veh, vid = self.sim.vehicle, self.ids[j]
        v, a = veh.getSpeed(vid), veh.getAcceleration(vid)
        u = a if j == 0 else (a - (1.0 - self.alpha[j - 1]) * self.acc[j]) / self.alpha[j - 1]
        x, y = veh.getPosition(vid)
        angle = veh.getAngle(vid)
        vx, vy = v * math.sin(math.radians(angle)), v * math.cos(math.radians(angle))
        t = self.sim.simulation.getTime()
        if consensus:
            fields = (v, a, x, y, t, veh.getLength(vid), u, vx, vy, angle)
            return ":".join([str(j), *(repr(float(z)) for z in fields)])
        return ":".join(repr(float(z)) for z in (v, a, x, y, t, u, vx, vy, angle))

    def deliver(self, theta: list[int], accel: Any = (), *, initial: bool = False) -> None:
        """The beacons of the step: follower ``i``'s link ``b`` arrives where bit ``b`` of
        ``theta[i + 1]`` is set; a commanded follower's acceleration ``accel[i + 1]`` is set as
        its fixed acceleration. Then every member's acceleration is kept for the next ``u``."""
        if len(theta) != len(self.ids):
            raise wire.WireError(f"link outcomes for {len(theta)} vehicles, the platoon has {len(self.ids)}")
        veh = self.sim.vehicle
        if any(f.commanded for f in self.followers) and not initial:
            if len(accel) != len(self.ids):
                raise wire.WireError(
                    f"accelerations for {len(accel)} vehicles, the platoon has {len(self.ids)}"
                    " (commanded CC followers need a version-3 command)"
                )
            for i, f in enumerate(self.followers):
                if f.commanded:
                    u = float(accel[i + 1])
                    if not math.isfinite(u):
                        raise wire.WireError(f"{self.ids[i + 1]}: commanded acceleration {u}")
                    veh.setParameter(self.ids[i + 1], P + "ccfa", f"1:{u!r}")
        beacons: dict[tuple[int, bool], str] = {}
        for i, f in enumerate(self.followers):
            if f.commanded:
                continue  # its controller, in the controller process, applies its beacons
            vid, mask = self.ids[i + 1], theta[i + 1]
            consensus = f.controller == CONSENSUS
            for b, sender in enumerate(f.links):
                if not (mask >> b) & 1:
                    continue
                if (sender, consensus) not in beacons:
                    beacons[(sender, consensus)] = self._beacon(sender, consensus)
                if consensus:
                    keys: tuple[str, ...] = ("ccvd",)
                elif i == 0:
                    keys = ("ccpsa", "cclsa")
                else:
                    keys = ("ccpsa",) if sender == i else ("cclsa",)
                for key in keys:
                    veh.setParameter(vid, P + key, beacons[(sender, consensus)])
        if not initial:
            self.acc = [veh.getAcceleration(v) for v in self.ids]

    def capped(self) -> list[int]:
        """After a step: the followers (0-based member index) where SUMO's caps may have bound,
        the command at the vehicle type's accel (maxNextSpeed), the engine at its limits, or the
        speed at the type's top speed: there the linear model does not hold."""
        veh, out = self.sim.vehicle, []
        for i in range(len(self.followers)):
            vid = self.ids[i + 1]
            a, v = veh.getAcceleration(vid), veh.getSpeed(vid)
            u = (a - (1.0 - self.alpha[i]) * self.acc[i + 1]) / self.alpha[i]
            tol = 1e-9 * max(1.0, self.accel, self.decel)
            f = self.followers[i]
            acc_cruise = f.controller == ACC and not f.commanded and u >= CC_ACCEL - tol
            if (
                acc_cruise
                or u >= self.accel - tol
                or a >= self.accel - tol
                or a <= -self.decel + tol
                or v >= self.max_speed - 1e-9
                or v <= 0.0
            ):
                out.append(i + 1)
        return out
