"""The shared fixtures (written by the Rust side) decode to the documented messages, and
encoding gives the same bytes back."""

import json
import math
import random
from array import array
from pathlib import Path

import pytest

from platoon_bridge import wire

FIXTURES = Path(__file__).resolve().parents[2] / "tests" / "fixtures" / "wire"


def _floats(values):
    return [math.nan if v is None else v for v in values]


def _same(a, b):
    return len(a) == len(b) and all((math.isnan(x) and math.isnan(y)) or x == y for x, y in zip(a, b))


def test_state_fixture():
    raw = (FIXTURES / "state-v2.bin").read_bytes()
    want = json.loads((FIXTURES / "state-v2.json").read_text())
    s = wire.State.decode(raw)
    assert (s.seq, s.run, s.time) == (want["seq"], want["run"], want["time"])
    for name in ("position", "speed", "gap", *wire.WORLD):
        assert _same(list(getattr(s, name)), _floats(want[name])), name
    assert list(s.between) == want["between"]
    assert list(s.flags) == want["flags"]
    assert s.encode() == raw


def test_version_1_fixtures_still_decode():
    """Messages of version 1 (no world geometry) decode, the geometry NaN."""
    s = wire.State.decode((FIXTURES / "state-v1.bin").read_bytes())
    want = json.loads((FIXTURES / "state-v1.json").read_text())
    for name in ("position", "speed", "gap"):
        assert _same(list(getattr(s, name)), _floats(want[name])), name
    assert list(s.flags) == want["flags"]
    assert all(len(getattr(s, name)) == 0 for name in wire.WORLD)
    assert s.encode() == (FIXTURES / "state-v1.bin").read_bytes()
    c = wire.Command.decode((FIXTURES / "command-v1.bin").read_bytes())
    assert list(c.theta) == json.loads((FIXTURES / "command-v1.json").read_text())["theta"]


def test_command_fixture():
    raw = (FIXTURES / "command-v2.bin").read_bytes()
    want = json.loads((FIXTURES / "command-v2.json").read_text())
    c = wire.Command.decode(raw)
    assert (c.seq, c.run) == (want["seq"], want["run"])
    assert _same(list(c.speed), _floats(want["speed"]))
    assert list(c.theta) == want["theta"]
    assert c.encode() == raw


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda b: b"XLTN" + b[4:], "bad magic"),
        (lambda b: b[:4] + b"\x09\x00" + b[6:], "wire version 9"),
        (lambda b: b[:-8], "layout"),
        (lambda b: b[:10], "shorter"),
    ],
)
def test_malformed_messages_are_rejected(mutate, message):
    raw = (FIXTURES / "state-v2.bin").read_bytes()
    with pytest.raises(wire.WireError, match=message):
        wire.State.decode(mutate(raw))
    with pytest.raises(wire.WireError, match="kind"):
        wire.Command.decode(raw)


def test_batch_fixture():
    """A batch holds each run's message whole, in order: the state fixture for run 3 (version 2)
    and the same state without the world geometry for run 4 (version 1)."""
    raw = (FIXTURES / "batch-v2.bin").read_bytes()
    seq, parts = wire.decode_batch(raw)
    assert seq == 42 and len(parts) == 2
    first, second = (wire.State.decode(p) for p in parts)
    assert bytes(parts[0]) == (FIXTURES / "state-v2.bin").read_bytes()
    assert (first.run, second.run) == (3, 4)
    assert len(second.x) == 0 and list(second.flags) == list(first.flags)
    assert wire.encode_batch(seq, [first.encode(), second.encode()]) == raw
    for cut in (len(raw) - 1, 30):
        with pytest.raises(wire.WireError, match="batch of 2"):
            wire.decode_batch(raw[:cut])
    with pytest.raises(wire.WireError, match="kind"):
        wire.decode_batch((FIXTURES / "state-v2.bin").read_bytes())


def _random_state(rng, seq, run, n):
    def floats():
        return array("d", [rng.choice([math.nan, -0.0, 1e300, rng.uniform(-1e4, 1e4)]) for _ in range(n)])

    return wire.State(
        seq=seq,
        run=run,
        time=rng.uniform(0, 1e5),
        position=floats(),
        speed=floats(),
        gap=floats(),
        between=array("I", bytes(4 * n)),
        flags=bytearray(n),
    )


@pytest.mark.parametrize("n, runs", [(1, 1), (3, 2), (11, 75), (8, 5)])
def test_a_flat_batch_is_the_batch_of_its_states(n, runs):
    """encode_flat_batch (a batched step's common case) gives the bytes of encode_batch of the
    runs' own State messages, for any values (NaN, -0.0 and huge included), any n (the
    padding) and any number of runs."""
    rng = random.Random(n * 1000 + runs)
    ids = [rng.randrange(2**32) for _ in range(runs)]
    states = [_random_state(rng, 7, r, n) for r in ids]
    for s in states[1:]:
        s.time = states[0].time
    flat = {
        name: array("d", [x for s in states for x in getattr(s, name)])
        for name in ("position", "speed", "gap")
    }
    got = wire.encode_flat_batch(7, ids, n, states[0].time, flat["position"], flat["speed"], flat["gap"])
    assert got == wire.encode_batch(7, [s.encode() for s in states])
    seq, parts = wire.decode_batch(got)
    assert seq == 7 and [wire.State.decode(p).run for p in parts] == ids


def test_a_batch_of_commands_is_read_in_one_pass_as_each_command():
    rng = random.Random(5)
    cmds = [
        wire.Command(
            seq=9,
            run=r,
            speed=array("d", [rng.choice([math.nan, -1.5, rng.uniform(0, 40)]) for _ in range(6)]),
            theta=bytearray(rng.randrange(2) for _ in range(6)),
        )
        for r in (4, 2, 17)
    ]
    raw = wire.encode_batch(9, [c.encode() for c in cmds])
    seq, got = wire.decode_commands(raw)
    assert seq == 9 and len(got) == 3
    assert (got.seqs, got.runs, got.counts) == ([9, 9, 9], [4, 2, 17], [6, 6, 6])
    assert _same(list(got.speed), [x for c in cmds for x in c.speed])
    for a, c in zip(got, cmds):
        assert a.encode() == c.encode()
    # A malformed command is named as Command.decode names it.
    bad = wire.encode_batch(9, [cmds[0].encode(), b"XLTN" + cmds[1].encode()[4:]])
    with pytest.raises(wire.WireError, match="bad magic"):
        wire.decode_commands(bad)
    short = wire.encode_batch(9, [cmds[0].encode()[:-8]])
    with pytest.raises(wire.WireError, match="layout"):
        wire.decode_commands(short)


def test_version_3_fixture_carries_the_link_outcomes():
    """A state with the link outcomes of the bridge's ns-3 channel is version 3, and reads
    back bit for bit; without them a state stays version 2 (or 1)."""
    raw = (FIXTURES / "state-v3.bin").read_bytes()
    want = json.loads((FIXTURES / "state-v3.json").read_text())
    s = wire.State.decode(raw)
    assert list(s.received) == want["link"]["received"]
    assert _same(list(s.rssi), _floats(want["link"]["rssi_dbm"]))
    assert _same(list(s.distance), _floats(want["link"]["distance_m"]))
    for name in ("position", "speed", "gap", *wire.WORLD):
        assert _same(list(getattr(s, name)), _floats(want[name])), name
    assert s.encode() == raw
    assert raw[4:6] == (3).to_bytes(2, "little")
    s.received, s.rssi, s.distance = bytearray(), wire.array("d"), wire.array("d")
    assert s.encode() == (FIXTURES / "state-v2.bin").read_bytes()


def test_command_v3_fixture():
    """A command with accelerations (``ccfa`` followers) is version 3; without, version 2."""
    raw = (FIXTURES / "command-v3.bin").read_bytes()
    want = json.loads((FIXTURES / "command-v3.json").read_text())
    c = wire.Command.decode(raw)
    assert int.from_bytes(raw[4:6], "little") == 3
    assert _same(list(c.accel), _floats(want["accel"]))
    assert _same(list(c.speed), _floats(want["speed"]))
    assert list(c.theta) == want["theta"]
    assert c.encode() == raw
    v2 = wire.Command(seq=c.seq, run=c.run, speed=c.speed, theta=c.theta)
    assert v2.encode() == (FIXTURES / "command-v2.bin").read_bytes()
    with pytest.raises(wire.WireError, match="different lengths"):
        wire.Command(seq=1, run=0, speed=c.speed, theta=c.theta, accel=array("d", [0.0])).encode()
