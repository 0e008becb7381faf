"""The bridge's side of the lockstep over Zenoh.

Order of events (every wait under a timeout):

1. Open a peer session with multicast scouting off, connected to the controller's endpoint.
2. Declare the command subscriber and watch the controller's liveliness token.
3. Ask the controller for the scene (a query on ``platoon/<run-id>/scene``).
4. Start SUMO, insert the platoon, declare the bridge's liveliness token, publish state 0.
5. For k = 0 .. steps-1: wait for command k, apply it, step, publish state k+1.
6. Publish the timings on ``platoon/<run-id>/timing``: per step, the round trip from encoding
   state k to holding the decoded command k (Zenoh both ways, both encodings, the controller's
   work), and the SUMO step apart from it.

A command for another step, a malformed message, a lost controller or a timeout ends the run
with a message that names the run and the step, and SUMO is closed.

A worker (``serve_worker``) repeats this for run after run on one Zenoh session. It declares the
liveliness token ``platoon/pool/<pool>/workers/<id>`` and, before each run, asks
``platoon/pool/<pool>/workers/<id>/next`` for the run id; an empty reply means no more work.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from . import contract, wire
from .batch import Batch
from .batch import encode as batch_message
from .scene import Scene, SceneConfig, SceneError

EXIT_OK = contract.EXIT["ok"]
EXIT_PROTOCOL = contract.EXIT["protocol"]
EXIT_GONE = contract.EXIT["gone"]
EXIT_TIMEOUT = contract.EXIT["timeout"]
EXIT_SCENE = contract.EXIT["scene"]


class LinkError(RuntimeError):
    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


def zenoh_config(*, connect: str | None, config_file: str | None, low_latency: bool = False) -> zenoh.Config:
    """The session's configuration. ``low_latency`` selects Zenoh's low-latency unicast
    transport with QoS off, which both ends must agree on: the controller asks for it when it
    runs on its own default configuration."""
    cfg = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    if low_latency:
        cfg.insert_json5("transport/unicast/lowlatency", "true")
        cfg.insert_json5("transport/unicast/qos/enabled", "false")
    if not config_file:
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("listen/endpoints", "[]")
        # Notice a hung peer within about a second, not the default ten.
        cfg.insert_json5("transport/link/tx/lease", "1000")
    if connect:
        cfg.insert_json5("connect/endpoints", json.dumps([connect]))
        cfg.insert_json5("connect/exit_on_failure", "true")
        cfg.insert_json5("connect/timeout_ms", "5000")
    return cfg


@dataclass
class Fault:
    """The test-only fault layer: ``PLATOON_BRIDGE_FAULT=KIND:RUN:STEP`` makes the bridge, in run
    RUN when about to publish the state of step STEP, drop that message (``drop``), send it
    twice (``duplicate``), send the previous state again instead (``reorder``), or SIGKILL
    itself (``kill``). Unset, it publishes every state once, in order. ``late-ask:0:MS`` is
    not a message fault: a worker waits MS milliseconds before asking for each next run
    (:func:`serve_worker`)."""

    kind: str = ""
    run: int = -1
    step: int = -1
    last: bytes = b""

    @classmethod
    def from_env(cls, runs: list[int]) -> Fault:
        """The fault of ``PLATOON_BRIDGE_FAULT`` if its run is one of ``runs`` (a batch's: the
        fault is then on the batch's message, which holds the run's state)."""
        spec = os.environ.get("PLATOON_BRIDGE_FAULT", "")
        if not spec:
            return cls()
        kind, r, k = spec.split(":")
        if kind not in ("drop", "duplicate", "reorder", "kill", "late-ask"):
            raise ValueError(f"PLATOON_BRIDGE_FAULT: unknown kind {kind!r}")
        return cls(kind=kind, run=int(r), step=int(k)) if int(r) in runs else cls()

    def put(self, publisher, payload: bytes, seq: int) -> None:
        if seq == self.step and self.kind != "late-ask":
            if self.kind == "kill":
                os.kill(os.getpid(), signal.SIGKILL)
            if self.kind == "drop":
                self.last = payload
                return
            if self.kind == "reorder":
                publisher.put(self.last)
                self.last = payload
                return
            if self.kind == "duplicate":
                publisher.put(payload)
        publisher.put(payload)
        self.last = payload


@dataclass
class Link:
    run_id: str
    timeout: float
    # The worker's view of its coordinator: true once it is gone (its token deleted, or the
    # session alone for over a second). Checked while waiting, so that a wait never outlives
    # the controller by more than a slice, whatever happened to the run's own token.
    peer_gone: Callable[[], bool] = lambda: False

    def run(self, *, session: zenoh.Session, gui: bool) -> int:
        inbox: queue.Queue = queue.Queue()

        def on_command(sample: zenoh.Sample) -> None:
            inbox.put(("command", sample.payload.to_bytes()))

        def on_controller(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                inbox.put(("gone", None))

        sub = session.declare_subscriber(wire.command_key(self.run_id), on_command)
        watch = session.liveliness().declare_subscriber(
            wire.controller_alive_key(self.run_id), on_controller, history=True
        )
        try:
            scene_json = self._scene(session, inbox)
            steps = int(scene_json["steps"])
            run = int(scene_json.get("run", 0))
            config = SceneConfig.from_json(scene_json["scene"])
            publisher = session.declare_publisher(wire.state_key(self.run_id))
            if scene_json.get("batch"):
                return self._run_batch(session, inbox, publisher, config, steps, list(scene_json["batch"]))
            with Scene(config=config, gui=gui, run=run) as scene:
                state = scene.insert()
                # The geometry goes first: the controller has it once the first state is there.
                session.put(wire.geometry_key(self.run_id), json.dumps(scene.geometry()))
                token = session.liveliness().declare_token(wire.bridge_alive_key(self.run_id))
                round_trip_ns: list[int] = []
                sumo_step_ns: list[int] = []
                try:
                    t_state = time.perf_counter_ns()
                    publisher.put(state.encode())
                    fault = Fault.from_env([run])
                    for k in range(steps):
                        command = self._next_command(inbox, k)
                        t_command = time.perf_counter_ns()
                        round_trip_ns.append(t_command - t_state)
                        state = scene.step(command)
                        t_state = time.perf_counter_ns()
                        sumo_step_ns.append(t_state - t_command)
                        payload = state.encode()
                        scene.phases.lap("encode")
                        fault.put(publisher, payload, state.seq)
                    timing = {
                        "round_trip_ns": round_trip_ns,
                        "sumo_step_ns": sumo_step_ns,
                        "phases_ns": scene.phases.to_json(),
                    }
                    session.put(wire.timing_key(self.run_id), json.dumps(timing))
                finally:
                    token.undeclare()
            return EXIT_OK
        finally:
            watch.undeclare()
            sub.undeclare()

    def _run_batch(self, session, inbox, publisher, config: SceneConfig, steps: int, runs: list[int]) -> int:
        """The runs of a batch in one SUMO. Each step's states go in :func:`parts` (consecutive
        runs, each part one batch message, in order) and the controller answers each part with
        its commands: while it computes one part's, the bridge reads and sends the next, or
        sets the speeds of the part before (the round trip overlapped with SUMO's work)."""
        split = parts(len(runs), len(config.members))
        with Batch(config=config, runs=runs) as batch:
            states = batch.insert()
            token = session.liveliness().declare_token(wire.bridge_alive_key(self.run_id))
            round_trip_ns: list[int] = []
            sumo_step_ns: list[int] = []
            ph = batch.phases
            try:
                t_step = time.perf_counter_ns()
                for a, b in split:
                    publisher.put(batch_message(states[a:b]))
                faults = [Fault.from_env(runs[a:b]) for a, b in split]
                for k in range(steps):
                    for a, b in split:
                        batch.apply(a, b, self._next_batch(inbox, k, runs[a:b]))
                    batch.advance()
                    for (a, b), fault in zip(split, faults):
                        message = batch_message(batch.read(a, b))
                        ph.lap("encode")
                        fault.put(publisher, message, k + 1)
                    # The bridge's SUMO work in the step, and the rest of its wall time: the
                    # round trip (encoding, Zenoh both ways, the controller, decoding) where
                    # it did not overlap SUMO's work.
                    t = time.perf_counter_ns()
                    sumo = ph.total() - ph.ns["encode"][-1]
                    sumo_step_ns.append(sumo)
                    round_trip_ns.append(t - t_step - sumo)
                    t_step = t
                timing = {
                    "round_trip_ns": round_trip_ns,
                    "sumo_step_ns": sumo_step_ns,
                    "phases_ns": batch.phases.to_json(),
                }
                session.put(wire.timing_key(self.run_id), json.dumps(timing))
            finally:
                token.undeclare()
        return EXIT_OK

    def _next_batch(self, inbox: queue.Queue, k: int, runs: list[int]) -> wire.Commands:
        """The batch of commands of step ``k``, one per run of the batch, in order."""
        payload = self._next_payload(inbox, k)
        try:
            seq, commands = wire.decode_commands(payload)
        except wire.WireError as e:
            raise LinkError(
                f"run {self.run_id}: bad batch of commands at step {k}: {e}", EXIT_PROTOCOL
            ) from None
        if seq != k or any(s != k for s in commands.seqs):
            raise LinkError(
                f"run {self.run_id}: commands for step {seq} arrived at step {k}: lockstep broken "
                "(a message was lost, repeated or reordered)",
                EXIT_PROTOCOL,
            )
        if commands.runs != runs:
            raise LinkError(
                f"run {self.run_id}: commands for runs {commands.runs}, the batch has {runs}", EXIT_PROTOCOL
            )
        return commands

    def _scene(self, session: zenoh.Session, inbox: queue.Queue) -> dict:
        """The scene of the run, asked for until it comes. Each query waits at most a second,
        and between queries a controller that went away ends the wait: a query to a dead
        controller would otherwise block for the whole timeout."""
        deadline = time.monotonic() + self.timeout
        while (left := deadline - time.monotonic()) > 0:
            for reply in session.get(wire.scene_key(self.run_id), timeout=min(1.0, left)):
                if reply.ok is not None:
                    return json.loads(reply.ok.payload.to_bytes())
            try:
                kind, _ = inbox.get_nowait()
            except queue.Empty:
                kind = None
            if kind == "gone" or self.peer_gone():
                raise LinkError(f"run {self.run_id}: the controller is gone before the scene", EXIT_GONE)
            time.sleep(0.05)
        raise LinkError(
            f"run {self.run_id}: no scene from the controller within {self.timeout} s", EXIT_TIMEOUT
        )

    def _next_command(self, inbox: queue.Queue, k: int) -> wire.Command:
        payload = self._next_payload(inbox, k)
        try:
            command = wire.Command.decode(payload)
        except wire.WireError as e:
            raise LinkError(f"run {self.run_id}: bad command at step {k}: {e}", EXIT_PROTOCOL) from None
        if command.seq != k:
            raise LinkError(
                f"run {self.run_id}: command for step {command.seq} arrived at step {k}: lockstep broken "
                "(a message was lost, repeated or reordered)",
                EXIT_PROTOCOL,
            )
        return command

    def _next_payload(self, inbox: queue.Queue, k: int) -> bytes:
        """The next message from the controller, for step ``k``."""
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkError(
                    f"run {self.run_id}: no command for step {k} within {self.timeout} s", EXIT_TIMEOUT
                )
            try:
                kind, payload = inbox.get(timeout=min(0.2, left))
                break
            except queue.Empty:
                if self.peer_gone():
                    gone = f"run {self.run_id}: the controller is gone at step {k}"
                    raise LinkError(gone, EXIT_GONE) from None
        if kind == "gone":
            raise LinkError(f"run {self.run_id}: the controller is gone at step {k}", EXIT_GONE)
        return payload


# Measured on the straight road (11 vehicles a run, 1 worker, median bridge step): batches of
# 12 runs (132 vehicles) gain nothing from halves (0.62 ms against 0.58), of 32 (352) about 5%,
# of 75 (825) 15% (2.0 ms against 2.35): below a few hundred vehicles the second message costs
# what the overlap saves.
PART_MIN_VEHICLES = 256


def parts(runs: int, vehicles: int) -> list[tuple[int, int]]:
    """How a batch of ``runs`` runs of ``vehicles`` members each sends each step's states:
    two halves of consecutive runs (the first the larger) from :data:`PART_MIN_VEHICLES`
    vehicles in all on, else one message."""
    if runs < 2 or runs * vehicles < PART_MIN_VEHICLES:
        return [(0, runs)]
    half = (runs + 1) // 2
    return [(0, half), (half, runs)]


def next_run(
    session: zenoh.Session, pool: str, worker_id: str, timeout: float | None, coordinator_gone=lambda: False
) -> str:
    """The id of the worker's next run, or "" when the coordinator says there is no more work.
    Waits up to ``timeout`` seconds for an answer (``None``: as long as it takes)."""
    deadline = None if timeout is None else time.monotonic() + timeout
    pause = 0.005 if timeout is not None else 0.05
    while deadline is None or time.monotonic() < deadline:
        if coordinator_gone():
            raise LinkError(f"worker {worker_id}: the coordinator is gone", EXIT_GONE)
        # The coordinator answers at once or not at all: a short query timeout, so that a
        # coordinator that died with a query in flight is noticed at the next round.
        for reply in session.get(wire.pool_next_key(pool, worker_id), timeout=1.0):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes().decode()
        time.sleep(pause)
    raise LinkError(f"worker {worker_id}: no run handed out within {timeout} s", EXIT_TIMEOUT)


def serve_worker(
    *,
    connect: str | None,
    pool: str,
    worker_id: str,
    once: bool,
    gui: bool,
    timeout: float,
    config_file: str | None,
    low_latency: bool = False,
) -> int:
    """Serves runs of ``pool`` one after another. With ``once`` (a worker that ``platoon cosim``
    spawned for itself) it exits at the first "no more work" or failed run; otherwise (a worker
    of a shared pool, started by hand) it keeps waiting for work until it is stopped, and a
    failed run is reported and does not end it."""
    try:
        session = zenoh.open(zenoh_config(connect=connect, config_file=config_file, low_latency=low_latency))
    except zenoh.ZError as e:
        print(
            f"platoon_bridge: worker {worker_id}: cannot open a Zenoh session "
            f"({connect or config_file}): {e}",
            file=sys.stderr,
        )
        return EXIT_GONE
    token = session.liveliness().declare_token(wire.pool_worker_key(pool, worker_id))
    gone = []

    def on_coordinator(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            gone.append(True)

    # A worker that `platoon cosim` spawned for itself goes with its coordinator: when its
    # liveliness token goes, or when the session has lost its only peer, the coordinator
    # (for more than a second: a reconnection may be under way).
    watch = (
        session.liveliness().declare_subscriber(wire.pool_coordinator_key(pool), on_coordinator, history=True)
        if once
        else None
    )
    lonely_since: list[float] = []

    def coordinator_gone() -> bool:
        if gone:
            return True
        if not once or config_file:
            return False
        if session.info.peers_zid():
            lonely_since.clear()
            return False
        if not lonely_since:
            lonely_since.append(time.monotonic())
        return time.monotonic() - lonely_since[0] > 1.0

    if not once:
        print(f"platoon_bridge: worker {worker_id} of pool {pool!r} ready", file=sys.stderr, flush=True)
    run_id = "-"
    # Test-only (``PLATOON_BRIDGE_FAULT=late-ask:0:MS``): wait MS milliseconds before asking
    # for each run after the first, as a slow worker on another machine may.
    late = os.environ.get("PLATOON_BRIDGE_FAULT", "")
    late_s = float(late.split(":")[2]) / 1e3 if late.startswith("late-ask:") else 0.0
    try:
        while True:
            if late_s and run_id != "-":
                time.sleep(late_s)
            run_id = next_run(
                session, pool, worker_id, timeout if once else None, coordinator_gone=coordinator_gone
            )
            if not run_id:
                if once:
                    return EXIT_OK
                time.sleep(0.2)
                continue
            if not once:
                print(f"platoon_bridge: worker {worker_id}: run {run_id}", file=sys.stderr, flush=True)
            try:
                code = Link(run_id=run_id, timeout=timeout, peer_gone=coordinator_gone).run(
                    session=session, gui=gui
                )
            except (LinkError, SceneError) as e:
                if once:
                    raise
                print(f"platoon_bridge: worker {worker_id}: run {run_id}: {e}", file=sys.stderr, flush=True)
                continue
            if code != EXIT_OK and once:
                return code
    except LinkError as e:
        print(f"platoon_bridge: {e}", file=sys.stderr)
        return e.code
    except SceneError as e:
        print(f"platoon_bridge: run {run_id}: {e}", file=sys.stderr)
        return EXIT_SCENE
    finally:
        if watch is not None:
            watch.undeclare()
        token.undeclare()
        session.close()


def serve(
    *,
    connect: str | None,
    run_id: str,
    gui: bool,
    timeout: float,
    config_file: str | None,
    low_latency: bool = False,
) -> int:
    try:
        session = zenoh.open(zenoh_config(connect=connect, config_file=config_file, low_latency=low_latency))
    except zenoh.ZError as e:
        print(
            f"platoon_bridge: run {run_id}: cannot open a Zenoh session ({connect or config_file}): {e}",
            file=sys.stderr,
        )
        return EXIT_GONE
    try:
        return Link(run_id=run_id, timeout=timeout).run(session=session, gui=gui)
    except LinkError as e:
        print(f"platoon_bridge: {e}", file=sys.stderr)
        return e.code
    except SceneError as e:
        print(f"platoon_bridge: run {run_id}: {e}", file=sys.stderr)
        return EXIT_SCENE
    finally:
        session.close()
