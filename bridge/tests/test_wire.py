"""The shared fixtures (written by the Rust side) decode to the documented messages, and
encoding gives the same bytes back."""

import json
import math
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
