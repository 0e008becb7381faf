"""The runs of a batch in one SUMO (``platoon cosim --batch B``): the copies of a scene on a
tiled network (:mod:`.tiles`), each a :class:`~.scene.Scene` sharing the one SUMO, stepped
together and reported as one batch message."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from array import array
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import wire
from .flat import all_nonnegative, gaps_ahead, route_positions
from .ns3channel import attach, placement
from .phases import Phases
from .scene import (
    Scene,
    SceneConfig,
    SceneError,
    StepEvents,
    _raw,
    _Simulation,
    _sumo_command,
    medium,
    resolve,
)
from .tiles import prefix as tile_prefix
from .tiles import tiled


@dataclass
class Flat(Sequence):
    """The states of every copy after a step of the common case (:meth:`Batch.step`), as flat
    arrays over the batch's members, copy ``j``'s at ``j n .. (j+1) n``: each copy's
    :class:`~.wire.State` on demand, and the batch message in one pass (:meth:`encode`)."""

    seq: int
    runs: list[int]
    n: int
    time: float
    position: array
    speed: array
    gap: array

    def __len__(self) -> int:
        return len(self.runs)

    def __getitem__(self, j):  # type: ignore[override]
        if isinstance(j, slice):
            return [self[i] for i in range(*j.indices(len(self)))]
        if not -len(self) <= j < len(self):
            raise IndexError(j)
        j %= len(self)
        a, b, n = j * self.n, (j + 1) * self.n, self.n
        return wire.State(
            seq=self.seq,
            run=self.runs[j],
            time=self.time,
            position=self.position[a:b],
            speed=self.speed[a:b],
            gap=self.gap[a:b],
            between=array("I", bytes(4 * n)),
            flags=bytearray(n),
        )

    def encode(self) -> bytes:
        """The batch message of the states: the bytes of ``encode_batch`` of each state's."""
        return wire.encode_flat_batch(
            self.seq, self.runs, self.n, self.time, self.position, self.speed, self.gap
        )


def encode(states: Sequence[wire.State]) -> bytes:
    """The batch message of a step's states, ``seq`` theirs: one pass for a :class:`Flat`."""
    if isinstance(states, Flat):
        return states.encode()
    return wire.encode_batch(states[0].seq, [s.encode() for s in states])


class Batch(_Simulation):
    """The runs of a batch in one SUMO (``platoon cosim --batch B``): run ``runs[j]`` drives
    copy ``j`` of the scene (:mod:`.tiles`: the network, routes and additional files with every
    id prefixed ``r<j>_`` and the copies apart), each copy a :class:`Scene` on the shared SUMO.
    One SUMO step moves every copy; the states and commands go as one batch message."""

    def __init__(self, *, config: SceneConfig, runs: list[int]) -> None:
        if config.world:
            raise SceneError("a batch reports no world geometry: runs with views run alone")
        import libsumo as sim

        self.sim = sim
        self.config = config
        self.runs = list(runs)
        self.phases = Phases()
        try:
            t = tiled(
                resolve(config.net),
                [resolve(r) for r in config.routes],
                [resolve(a) for a in config.additional],
                len(runs),
            )
        except (OSError, RuntimeError, ET.ParseError) as e:
            raise SceneError(f"cannot tile the scene for a batch of {len(runs)}: {e}") from None
        self._cmd = _sumo_command(config, gui=False, net=t.net, routes=t.routes, additional=t.additional)
        sim.start(self._cmd)
        self._closed = False
        self.copies = [
            Scene(config=config, run=r, shared=(sim, tile_prefix(j))) for j, r in enumerate(self.runs)
        ]
        total = sum(len(c.ids) for c in self.copies)
        for c in self.copies:
            c.population = total
        # The common case at batch level (:meth:`_apply_flat`, :meth:`_read_flat`): the members
        # of every copy in one flat list, each copy's checks made once for all.
        first = self.copies[0]
        self._flat = (
            not first.traffic
            and not config.respect_limits
            and config.lane_changes == "off"
            and config.channel is None
        )
        # The bridge's channel (ns-3): one medium for the batch, a channel of its own per copy.
        self.medium = medium(config, self.runs, len(first.ids)) if config.channel else None
        self._pending: list[wire.State] = []
        self._n = len(first.ids)
        self._ids = [vid for c in self.copies for vid in c.ids]
        self._lengths = np.array([x for c in self.copies for x in c.lengths], dtype=float)
        self._offsets = np.zeros(0)
        self._speeds: dict[int, array | None] = {}  # the flat speeds each part set this step

    def _share(self, *, stepped: bool) -> None:
        """What every copy asks SUMO about all vehicles, asked once for all: their count, the
        set of them where a copy needs it, and (``stepped``: after a step) the step's events."""
        c, first = self.config, self.copies[0]
        count = self.sim.vehicle.getIDCount()
        needed = first.traffic or count != first.population
        if stepped:
            needed |= c.respect_limits or c.lane_changes != "off"
        present = set(self.sim.vehicle.getIDList()) if needed else None
        events = StepEvents.of(self.sim) if stepped else None
        for copy in self.copies:
            copy.present_now, copy.count_now, copy.events_now = present, count, events

    def insert(self) -> list[wire.State]:
        """Warms up, inserts every copy's platoon and returns their states k = 0."""
        self.copies[0].warm_up()
        for c in self.copies:
            c.add()
        self.sim.simulationStep()
        self._share(stepped=True)
        self._offsets = np.array([x for c in self.copies for x in c.start_offset], dtype=float)
        states = [c.inserted() for c in self.copies]
        if self.medium is not None:
            for s, r in zip(
                states, self.medium.run_round([placement(c, s) for c, s in zip(self.copies, states)])
            ):
                attach(s, r)
        return states

    def step(self, commands: Sequence[wire.Command]) -> Sequence[wire.State]:
        """Applies every copy's command of step k, steps SUMO once: the states k+1 (a
        :class:`Flat` in the common case, the same states). The batch as one part:
        :meth:`apply`, :meth:`advance` and :meth:`read` of every copy."""
        if len(commands) != len(self.copies):
            raise SceneError(f"{len(commands)} commands for a batch of {len(self.copies)} runs")
        self.apply(0, len(self.copies), commands)
        self.advance()
        return self.read(0, len(self.copies))

    def apply(self, a: int, b: int, commands: Sequence[wire.Command]) -> None:
        """Sets the speeds of command k of copies ``a .. b`` (a part of the batch, in order:
        the part at 0 opens the step), for the next :meth:`advance`."""
        if len(commands) != b - a:
            raise SceneError(f"{len(commands)} commands for the {b - a} runs {a}..{b} of the batch")
        ph = self.phases
        if a == 0:
            ph.start()
            self._share(stepped=False)
        else:
            ph.resume()
        speeds = self._apply_flat(a, b, commands) if self._flat else None
        if speeds is None:
            for c, command in zip(self.copies[a:b], commands):
                c.apply(command)
        self._speeds[a] = speeds
        ph.lap("apply")

    def advance(self) -> None:
        """One SUMO step of every copy, after every part's :meth:`apply`."""
        ph = self.phases
        ph.resume()
        self.sim.simulationStep()
        ph.lap("step")
        self._share(stepped=True)
        ph.lap("events")

    def read(self, a: int, b: int) -> Sequence[wire.State]:
        """The states k+1 of copies ``a .. b`` after :meth:`advance` (a :class:`Flat` where
        their :meth:`apply` and the step were the common case)."""
        ph = self.phases
        ph.resume()
        speeds = self._speeds.pop(a, None)
        if self.medium is not None:
            return self._read_with_links(a, b)
        states = self._read_flat(a, b, speeds) if speeds is not None else None
        if states is None:
            states = [c.stepped() for c in self.copies[a:b]]
        ph.lap("read")
        return states

    def _read_with_links(self, a: int, b: int) -> list[wire.State]:
        """:meth:`read` where the bridge runs the channel (ns-3): the first part reads every
        copy's state and runs the step's beacon round for all copies at once (one ns-3, a
        channel per copy); every part gets its copies' states with their link outcomes."""
        ph = self.phases
        if a == 0:
            self._pending = [c.stepped() for c in self.copies]
            ph.lap("read")
            assert self.medium is not None
            rounds = self.medium.run_round([placement(c, s) for c, s in zip(self.copies, self._pending)])
            for s, r in zip(self._pending, rounds):
                attach(s, r)
            ph.lap("channel")
        return self._pending[a:b]

    def _apply_flat(self, a: int, b: int, commands: Sequence[wire.Command]) -> array | None:
        """:meth:`Scene.apply` of copies ``a .. b`` at once, where every one of them would
        take its common case: every member there, none left to SUMO, every speed a number
        >= 0. Returns the speeds set, flat; ``None`` (nothing set) where a copy would not, for
        the copies' own :meth:`Scene.apply`."""
        copies = self.copies[a:b]
        if copies[0].count_now != copies[0].population or any(c.left_to_sumo for c in copies):
            return None
        if isinstance(commands, wire.Commands):  # read in one pass (decode_commands)
            seqs, counts, speeds = commands.seqs, commands.counts, commands.speed
        else:
            seqs, counts = [c.seq for c in commands], [len(c.speed) for c in commands]
            speeds = array("d")
            for command in commands:
                speeds.extend(command.speed)
        for c, seq, count in zip(copies, seqs, counts):
            if seq != c.seq:
                raise SceneError(f"command for step {seq} while at step {c.seq}: lockstep broken")
            if count != len(c.ids):
                raise SceneError(f"command for {count} vehicles, the platoon has {len(c.ids)}")
        if not all_nonnegative(speeds):
            return None
        none_clipped, n = bytes(self._n), self._n
        for j, c in enumerate(copies):
            c.clipped[:] = none_clipped
            c.commanded = speeds[j * n : (j + 1) * n].tolist()
        deque(map(_raw(self.sim, "setSpeed"), self._ids[a * n : b * n], speeds), maxlen=0)
        return speeds

    def _read_flat(self, a: int, b: int, speeds: array) -> Flat | None:
        """:meth:`Scene.stepped` of copies ``a .. b`` at once after their :meth:`_apply_flat`,
        where every one of them would take :meth:`Scene._state_fast`: every member there, and
        no collision, teleport, emergency stop or arrival anywhere. The same states, as flat
        arrays: route positions (start offset plus odometer), the commanded speeds (realised
        exactly), the gaps from the positions, nobody between, no flags. ``None`` (nothing
        read) otherwise, for the copies' own :meth:`Scene.stepped`."""
        first, n = self.copies[0], self._n
        ev = first.events_now
        if (
            first.count_now != first.population
            or ev is None
            or ev.collided
            or ev.teleported
            or ev.emergency
            or ev.arrived
        ):
            return None
        lo, hi = a * n, b * n
        # The arithmetic of Scene._state_fast, elementwise over the part's members (IEEE
        # doubles either way: the same bits): position = start offset + odometer, and
        # gap[i] = (position[i-1] - position[i]) - length[i-1], NaN for each copy's leader.
        distances = array("d", map(_raw(self.sim, "getDistance"), self._ids[lo:hi]))
        position = route_positions(distances, self._offsets[lo:hi])
        gap = gaps_ahead(position, self._lengths[lo:hi], n)
        for j, c in enumerate(self.copies[a:b]):
            c.seq += 1
            c.emergency = ()
            c.speed_before = speeds[j * n : (j + 1) * n]
        return Flat(
            seq=self.copies[a].seq,
            runs=self.runs[a:b],
            n=n,
            time=ev.time,
            position=position,
            speed=speeds,
            gap=gap,
        )
