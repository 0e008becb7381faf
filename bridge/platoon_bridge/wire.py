"""The wire contract, version 3: the mirror of ``rust/wire/src/lib.rs``.

All little-endian. Arrays are decoded with :meth:`array.array.frombytes`, with no per-field
work::

    header   16 bytes  magic "PLTN" | version u16 | kind u16 | seq u64
    State    n u32 | run u32 | time f64 | position f64[n] | speed f64[n] | gap f64[n]
             | x f64[n] | y f64[n] | heading f64[n] | lon f64[n] | lat f64[n]   (version 2)
             | rssi f64[n] | distance f64[n]                                      (version 3)
             | between u32[n] | flags u8[n] | received u8[n] (version 3) | zero padding to 8
    Command  n u32 | run u32 | speed f64[n] | accel f64[n] (version 3) | theta u8[n]
             | zero padding to a multiple of 8
    Batch    count u32 | zero u32 | count x (len u32 | zero u32 | one State or Command)

A batch (kind 3) carries the states, or the commands, of the runs one SUMO steps together on
disjoint copies of the network, each run's message whole, in the batch's run order; its ``seq``
is the step. A single run's messages are not wrapped. A step's states may come in several batch
messages, each of the next consecutive runs (:func:`.link.parts`: two halves of a large batch),
each answered by one batch of the commands of its runs.

Version 2 adds the world geometry: network coordinates of the centre of each member's
footprint on its lane, the heading (radians, counter-clockwise from the x axis) and the
centre's WGS84 longitude and latitude where the net is geo-referenced (NaN otherwise).
Version 1 messages still decode, with those arrays empty, and encode as version 1 again.

Version 3 adds the link outcomes of the bridge's own channel (ns-3, :mod:`.ns3channel`): per
member, whether it received its predecessor's beacon of the step (1 for the leader), the
beacon's received power [dBm] (NaN when lost) and the antenna distance [m]. On SUMO's CC model
``received`` is each follower's mask of its links (bit ``b`` its ``b``-th sender's beacon, the
relay's order), and the power and distance its first link's. A state is version 3 only when it
carries them. Commands and batch headers are written as version 2
(``COMMAND_VERSION``), as before.
"""

from __future__ import annotations

import math
import struct
import sys
from array import array
from collections.abc import Sequence
from dataclasses import dataclass, field

from . import contract

MAGIC = b"PLTN"
VERSION = contract.WIRE_VERSION
COMMAND_VERSION = contract.COMMAND_VERSION
OLDEST_VERSION = 1
WORLD = ("x", "y", "heading", "lon", "lat")
KIND_STATE = 1
KIND_COMMAND = 2
KIND_BATCH = 3
_HEADER = struct.Struct("<4sHHQ")
_COUNTS = struct.Struct("<II")
_HEAD_COUNTS = struct.Struct("<4sHHQII")
_LITTLE = sys.byteorder == "little"

COLLIDED = contract.FLAGS["collided"]
TELEPORTED = contract.FLAGS["teleported"]
CLIPPED = contract.FLAGS["clipped"]
MISSING = contract.FLAGS["missing"]
LANE_CHANGED = contract.FLAGS["lane_changed"]
MOTION_SHIFT = contract.FLAGS["motion_shift"]
MOTION_MASK = contract.FLAGS["motion_mask"]


def with_motion(flags: int, kind: int) -> int:
    """``flags`` with the motion kind ``kind`` (bits 5-7: why the motion differs from the command)."""
    return (flags & ~MOTION_MASK & 0xFF) | ((kind << MOTION_SHIFT) & MOTION_MASK)


class WireError(ValueError):
    """Bytes that are not a valid message."""


def _pad8(x: int) -> int:
    return (x + 7) // 8 * 8


def state_len(n: int, version: int = COMMAND_VERSION) -> int:
    world = 5 * 8 if version >= 2 else 0
    link = 8 + 8 + 1 if version >= 3 else 0
    return 16 + _pad8(8 + 8 + n * (8 + 8 + 8 + world + link + 4 + 1))


def command_len(n: int, version: int = COMMAND_VERSION) -> int:
    accel = 8 if version >= 3 else 0
    return 16 + _pad8(8 + n * (8 + accel + 1))


def _nan(n: int) -> array:
    return array("d", [math.nan]) * n


def _array(typecode: str, data: bytes | memoryview) -> array:
    a = array(typecode)
    a.frombytes(data)
    if not _LITTLE:
        a.byteswap()
    return a


def _bytes(a: array) -> bytes:
    if _LITTLE:
        return a.tobytes()
    b = array(a.typecode, a)
    b.byteswap()
    return b.tobytes()


@dataclass
class State:
    """The SUMO side of step ``seq``: vehicle 0 is the leader."""

    seq: int
    run: int
    time: float
    position: array = field(default_factory=lambda: array("d"))
    speed: array = field(default_factory=lambda: array("d"))
    gap: array = field(default_factory=lambda: array("d"))
    between: array = field(default_factory=lambda: array("I"))
    flags: bytearray = field(default_factory=bytearray)
    # Version 2: the world geometry (NaN where unknown; empty means all NaN).
    x: array = field(default_factory=lambda: array("d"))
    y: array = field(default_factory=lambda: array("d"))
    heading: array = field(default_factory=lambda: array("d"))
    lon: array = field(default_factory=lambda: array("d"))
    lat: array = field(default_factory=lambda: array("d"))
    # Version 3: the link outcomes of the bridge's channel (empty: none).
    received: bytearray = field(default_factory=bytearray)
    rssi: array = field(default_factory=lambda: array("d"))
    distance: array = field(default_factory=lambda: array("d"))

    def encode(self) -> bytes:
        """Version 3 when the state carries link outcomes (``received`` non-empty), else 2
        when it carries the world geometry (any world array non-empty; the empty ones are
        NaN), else version 1, which is smaller."""
        n = len(self.position)
        if {len(self.speed), len(self.gap), len(self.between), len(self.flags)} != {n}:
            raise WireError("arrays of different lengths")
        if len(self.received):
            version = 3
            if {len(self.received), len(self.rssi), len(self.distance)} != {n}:
                raise WireError("arrays of different lengths")
        else:
            version = 2 if any(len(getattr(self, name)) for name in WORLD) else 1
        world = []
        link: list[array] = [self.rssi, self.distance] if version == 3 else []
        if version >= 2:  # the common version-1 path builds nothing
            world = [getattr(self, name) if len(getattr(self, name)) else _nan(n) for name in WORLD]
            if any(len(w) != n for w in world):
                raise WireError("arrays of different lengths")
        body = b"".join(
            (
                _HEADER.pack(MAGIC, version, KIND_STATE, self.seq),
                _COUNTS.pack(n, self.run),
                struct.pack("<d", self.time),
                _bytes(array("d", self.position)),
                _bytes(array("d", self.speed)),
                _bytes(array("d", self.gap)),
                *(_bytes(array("d", w)) for w in world),
                *(_bytes(array("d", w)) for w in link),
                _bytes(array("I", self.between)),
                bytes(self.flags),
                bytes(self.received),
            )
        )
        return body + bytes(state_len(n, version) - len(body))

    @classmethod
    def decode(cls, data: bytes | memoryview) -> State:
        version, seq, n, run = _open(data, KIND_STATE, state_len)
        m = memoryview(data)
        at = 24
        (time,) = struct.unpack_from("<d", m, at)
        at += 8
        arrays = {}
        for name in ("position", "speed", "gap", *(WORLD if version >= 2 else ())):
            arrays[name] = _array("d", m[at : at + 8 * n])
            at += 8 * n
        for name in WORLD if version < 2 else ():
            arrays[name] = array("d")  # none: encodes as version 1 again
        for name in ("rssi", "distance"):
            arrays[name] = _array("d", m[at : at + 8 * n]) if version >= 3 else array("d")
            at += 8 * n if version >= 3 else 0
        between = _array("I", m[at : at + 4 * n])
        at += 4 * n
        flags = bytearray(m[at : at + n])
        at += n
        received = bytearray(m[at : at + n]) if version >= 3 else bytearray()
        return cls(seq=seq, run=run, time=time, between=between, flags=flags, received=received, **arrays)


@dataclass
class Command:
    """The controller's answer for step ``seq``. A speed of NaN leaves the vehicle to SUMO.
    ``accel`` (version 3; empty otherwise) is the acceleration commanded to CC followers whose
    controller runs in the controller process (``ccfa``), NaN for the others."""

    seq: int
    run: int
    speed: array = field(default_factory=lambda: array("d"))
    theta: bytearray = field(default_factory=bytearray)
    accel: array = field(default_factory=lambda: array("d"))

    def encode(self) -> bytes:
        n = len(self.speed)
        if len(self.theta) != n or len(self.accel) not in (0, n):
            raise WireError("arrays of different lengths")
        version = 3 if len(self.accel) else COMMAND_VERSION
        body = b"".join(
            (
                _HEADER.pack(MAGIC, version, KIND_COMMAND, self.seq),
                _COUNTS.pack(n, self.run),
                _bytes(array("d", self.speed)),
                _bytes(array("d", self.accel)),
                bytes(self.theta),
            )
        )
        return body + bytes(command_len(n, version) - len(body))

    @classmethod
    def decode(cls, data: bytes | memoryview) -> Command:
        version, seq, n, run = _open(data, KIND_COMMAND, command_len)
        m = memoryview(data)
        speed = _array("d", m[24 : 24 + 8 * n])
        at = 24 + 8 * n
        accel = array("d")
        if version >= 3:
            accel = _array("d", m[at : at + 8 * n])
            at += 8 * n
        theta = bytearray(m[at : at + n])
        return cls(seq=seq, run=run, speed=speed, theta=theta, accel=accel)


def _open_header(data: bytes | memoryview, kind: int) -> tuple[int, int]:
    """The header checked (and the counts after it there): ``(version, seq)``."""
    if len(data) < 24:
        raise WireError(f"message of {len(data)} bytes is shorter than its 24-byte header")
    magic, version, k, seq = _HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        raise WireError(f"bad magic {magic!r}: not a platoon message")
    if not OLDEST_VERSION <= version <= VERSION:
        raise WireError(f"wire version {version}, this bridge speaks versions {OLDEST_VERSION} to {VERSION}")
    if k != kind:
        raise WireError(f"message kind {k}, expected {kind}")
    return version, seq


def _open(data: bytes | memoryview, kind: int, layout) -> tuple[int, int, int, int]:
    version, seq = _open_header(data, kind)
    n, run = _COUNTS.unpack_from(data, 16)
    if n > 1_000_000:
        raise WireError(f"vehicle count {n} exceeds the limit of 1,000,000")
    need = layout(n, version)
    if len(data) != need:
        raise WireError(f"message of {len(data)} bytes, but its layout for n = {n} takes {need}")
    return version, seq, n, run


_PART = struct.Struct("<II")


def encode_batch(seq: int, parts: list[bytes]) -> bytes:
    """The batch of step ``seq``: the encoded messages ``parts``, in the batch's run order."""
    out = [_HEADER.pack(MAGIC, COMMAND_VERSION, KIND_BATCH, seq), _PART.pack(len(parts), 0)]
    for p in parts:
        out.append(_PART.pack(len(p), 0))
        out.append(p)
    return b"".join(out)


def encode_flat_batch(
    seq: int, runs: list[int], n: int, time: float, position: array, speed: array, gap: array
) -> bytes:
    """The batch of step ``seq`` of version-1 states of ``len(runs)`` runs of ``n`` members
    each, from flat arrays (run ``runs[j]``'s members at ``j n .. (j+1) n``), with nobody
    between two members and no flags: the bytes of :func:`encode_batch` of those
    :class:`State` messages, built in one pass with no per-run objects (a batched step's common
    case, :class:`~.batch.Batch`)."""
    size = state_len(n, 1)
    width = 8 * n
    # After header, counts, time and the three arrays: between, flags and the padding, all zero.
    tail = bytes(size - (32 + 3 * width))
    pos, spd, gp = (memoryview(_bytes(a)) for a in (position, speed, gap))
    part, head, t = _PART.pack(size, 0), _HEADER.pack(MAGIC, 1, KIND_STATE, seq), struct.pack("<d", time)
    out = [_HEADER.pack(MAGIC, COMMAND_VERSION, KIND_BATCH, seq), _PART.pack(len(runs), 0)]
    for j, run in enumerate(runs):
        a, b = j * width, (j + 1) * width
        out += (part, head, _COUNTS.pack(n, run), t, pos[a:b], spd[a:b], gp[a:b], tail)
    return b"".join(out)


class Commands(Sequence):
    """The commands of a batch message (:func:`decode_commands`): each run's
    :class:`Command` on demand, and, read in one pass, every command's ``seq``, ``run`` and
    vehicle count, and every speed in one flat array (run ``j``'s at ``j n .. (j+1) n`` when
    every command has ``n`` vehicles)."""

    def __init__(self, parts: list[memoryview]) -> None:
        self.parts = parts
        self.seqs: list[int] = []
        self.runs: list[int] = []
        self.counts: list[int] = []
        self.speed = array("d")
        for p in parts:
            if len(p) < 24:
                Command.decode(p)  # raises, naming what is wrong
            magic, version, kind, seq, n, run = _HEAD_COUNTS.unpack_from(p, 0)
            if not (
                magic == MAGIC
                and kind == KIND_COMMAND
                and OLDEST_VERSION <= version <= VERSION
                and n <= 1_000_000
                and len(p) == command_len(n, version)
            ):
                Command.decode(p)  # raises, naming what is wrong
            self.seqs.append(seq)
            self.runs.append(run)
            self.counts.append(n)
            self.speed.frombytes(p[24 : 24 + 8 * n])
        if not _LITTLE:
            self.speed.byteswap()
        self._decoded: list[Command] | None = None

    def __len__(self) -> int:
        return len(self.parts)

    def __getitem__(self, j):  # type: ignore[override]
        if self._decoded is None:
            self._decoded = [Command.decode(p) for p in self.parts]
        return self._decoded[j]


def decode_commands(data: bytes | memoryview) -> tuple[int, Commands]:
    """The step and the commands of a batch of commands."""
    seq, parts = decode_batch(data)
    return seq, Commands(parts)


def decode_batch(data: bytes | memoryview) -> tuple[int, list[memoryview]]:
    """The step and the (undecoded) messages of a batch."""
    _, seq = _open_header(data, KIND_BATCH)
    (count, _) = _PART.unpack_from(data, 16)
    m, at, parts = memoryview(data), 24, []
    for i in range(count):
        if at + 8 > len(m):
            raise WireError(f"batch of {count} messages: ends before message {i}")
        (n, _) = _PART.unpack_from(m, at)
        at += 8
        if at + n > len(m):
            raise WireError(f"batch of {count} messages: message {i} of {n} bytes runs past the end")
        parts.append(m[at : at + n])
        at += n
    if at != len(m):
        raise WireError(f"batch of {count} messages: {len(m) - at} bytes after the last message")
    return seq, parts


def state_key(run_id: str) -> str:
    return contract.key("state", run=run_id)


def command_key(run_id: str) -> str:
    return contract.key("command", run=run_id)


def bridge_alive_key(run_id: str) -> str:
    return contract.key("bridge_alive", run=run_id)


def controller_alive_key(run_id: str) -> str:
    return contract.key("controller_alive", run=run_id)


def scene_key(run_id: str) -> str:
    return contract.key("scene", run=run_id)


def pool_worker_key(pool: str, worker_id: str) -> str:
    """A worker bridge's liveliness token in a pool."""
    return contract.key("pool_worker", pool=pool, worker=worker_id)


def pool_coordinator_key(pool: str) -> str:
    """The coordinator's liveliness token: a worker that ``platoon cosim`` spawned exits when it
    goes."""
    return contract.key("pool_coordinator", pool=pool)


def pool_next_key(pool: str, worker_id: str) -> str:
    """Worker to coordinator, a query before each run: the reply is the next run id, or empty
    when there is no more work."""
    return contract.key("pool_next", pool=pool, worker=worker_id)


def geometry_key(run_id: str) -> str:
    """Bridge to controller, once before the first state: the route's lane shapes, the members'
    sizes and the net's geo-reference (JSON)."""
    return contract.key("geometry", run=run_id)


def timing_key(run_id: str) -> str:
    """Bridge to controller, once after the last state: wall-clock timings (JSON)."""
    return contract.key("timing", run=run_id)
