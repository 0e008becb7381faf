"""The bridge process over a real Zenoh session on loopback (multicast scouting off, port 0
read back), with a real headless SUMO. The test plays the controller side of the protocol."""

import json
import os
import queue
import subprocess
import sys
import time
import uuid
from array import array
from pathlib import Path

import pytest
import zenoh

from platoon_bridge import wire

ROOT = Path(__file__).resolve().parents[2]
NET = str(ROOT / "sumo_scenarios" / "straight" / "straight.net.xml")
TS = 0.5


def controller_session():
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    c.insert_json5("adminspace/enabled", "true")
    c.insert_json5("transport/link/tx/lease", "1000")
    s = zenoh.open(c)
    zid = str(s.info.zid())
    for reply in s.get(f"@/{zid}/peer", timeout=5.0):
        if reply.ok is not None:
            loc = [x for x in json.loads(reply.ok.payload.to_bytes())["locators"] if x.startswith("tcp/")]
            return s, loc[0]
    raise TimeoutError("no admin-space reply")


class Controller:
    """The controller's side of the lockstep, for the test."""

    def __init__(self, *, steps):
        self.run_id = f"test-{uuid.uuid4().hex[:8]}"
        self.session, self.endpoint = controller_session()
        self.states = queue.Queue()
        scene = {
            "steps": steps,
            "run": 0,
            "scene": {
                "net": NET,
                "route": ["road"],
                "step_length": TS,
                "depart_pos": 100.0,
                "seed": 1,
                "members": [
                    {"id": "p0", "length": 5.0, "min_gap": 0.0},
                    {"id": "p1", "length": 5.0, "min_gap": 2.0},
                ],
            },
        }
        self.queryable = self.session.declare_queryable(
            wire.scene_key(self.run_id), lambda q: q.reply(q.key_expr, json.dumps(scene).encode())
        )
        self.sub = self.session.declare_subscriber(
            wire.state_key(self.run_id), lambda s: self.states.put(s.payload.to_bytes())
        )
        self.pub = self.session.declare_publisher(wire.command_key(self.run_id))
        self.token = self.session.liveliness().declare_token(wire.controller_alive_key(self.run_id))
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "platoon_bridge",
                "--connect",
                self.endpoint,
                "--run-id",
                self.run_id,
                "--timeout",
                "5",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )

    def state(self, timeout=30.0):
        return wire.State.decode(self.states.get(timeout=timeout))

    def command(self, seq, speeds):
        self.pub.put(
            wire.Command(
                seq=seq, run=0, speed=array("d", speeds), theta=bytearray([1] * len(speeds))
            ).encode()
        )

    def wait(self, timeout=10.0):
        try:
            _, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise
        return self.proc.returncode, err.decode()

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        self.session.close()


@pytest.fixture
def controller():
    made = []

    def make(**kw):
        c = Controller(**kw)
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()


def test_lockstep_run_over_zenoh(controller):
    c = controller(steps=20)
    st = c.state()
    assert st.seq == 0 and list(st.position) == [100.0, 93.0]
    for k in range(20):
        c.command(k, [10.0, 9.0])
        nxt = c.state(timeout=5)
        assert nxt.seq == k + 1
        assert nxt.position[0] == st.position[0] + 10.0 * TS
        assert nxt.position[1] == st.position[1] + 9.0 * TS
        st = nxt
    code, err = c.wait()
    assert code == 0, err


def test_a_command_for_the_wrong_step_fails_loudly(controller):
    c = controller(steps=10)
    c.state()
    c.command(0, [1.0, 1.0])
    c.state(timeout=5)
    c.command(2, [1.0, 1.0])  # step 1 skipped
    code, err = c.wait()
    assert code == 3, err
    assert c.run_id in err and "step 2 arrived at step 1" in err


def test_the_bridge_exits_when_the_controller_is_gone(controller):
    c = controller(steps=1000)
    c.state()
    t0 = time.monotonic()
    c.token.undeclare()
    code, err = c.wait(timeout=5)
    assert time.monotonic() - t0 < 2.0
    assert code == 4, err
    assert "controller is gone at step 0" in err
