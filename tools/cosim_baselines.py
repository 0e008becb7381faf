#!/usr/bin/env python3
"""The co-simulation baselines of `platoon bench`: the same scene and control law as
`platoon cosim`, coupled to SUMO the usual ways, timed per step.

    python tools/cosim_baselines.py SCENARIO.toml --loop traci|traci-subscribe|libsumo|floor [--steps K] [--runs R] [--batch B]

- traci: a Python controller drives `sumo` through the `traci` package, one call per vehicle
  command and per position read, as Plexe, Veins, Flow and OpenCDA do.
- traci-subscribe: the same with TraCI subscriptions: one call per step for all positions.
- libsumo: in-process libsumo, the control law in Python inside the same process: the limit
  for any out-of-process design.
- floor: SUMO's own floor for any design that commands and reads every vehicle through
  libsumo: the runs in batches of B copies of the scene in one SUMO (the bridge's tiled net,
  `platoon cosim --batch B`), and per step only one ``setSpeed`` per vehicle,
  ``simulationStep``, and one ``getDistance`` and ``getSpeed`` per vehicle (libsumo's compiled
  functions, as the bridge calls them): no control law, no events, no messages. Timed as a
  whole like the ensembles (SUMO's start, tiling and insertion included).

The scene is set up by the bridge's own `Scene` (same network, insertion at rest or, for a
platoon formed in motion, at the leader's speed with the equilibrium gaps; speed mode, lane
changes off). The baselines' controller starts from zero states either way: they time a step,
whose cost does not depend on the states. The control law is the scenario's, written with numpy over the followers
(a homogeneous platoon: every follower the same plant, controller and strategy; plant
G = g/(z-1), so the speed command is g û / Ts): the strategy equations of section 2.2.1 and
K in controllable canonical form, as in tools/numpy_mc_baseline.py. Channel outcomes are
Bernoulli(p) from numpy. Per step the clock covers: reading the positions, the control law,
the speed commands and `simulationStep`.

Prints one line of JSON: loop, vehicles, steps, median_us, p99_us, vehicle_steps_per_second.

With ``--runs R`` it is an ensemble: R runs one after another in one SUMO, each after a
``load`` of the scene (``traci.load`` or ``libsumo.load``: the careful way to reuse one SUMO),
with fresh controller states and channel draws per run, timed as a whole (set-up, loads and
insertion included). Prints loop, vehicles, runs, steps, seconds, run_steps_per_second and
vehicle_steps_per_second.
"""
import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "bridge"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
import tomllib  # noqa: E402

from numpy_mc_baseline import ScenarioError, load_scenario, tf2ss  # noqa: E402
from platoon_bridge.config import Member  # noqa: E402
from platoon_bridge.scene import Scene, SceneConfig  # noqa: E402


class Law:
    """The scenario's strategy and controller for the followers, vectorised over them."""

    def __init__(self, sc, seed=1):
        v0 = sc["vehicles"][0]
        for v in sc["vehicles"]:
            if (v["strategy"], v["h"], v["p"]) != (v0["strategy"], v0["h"], v0["p"]) or \
                    any(not np.array_equal(a, b) for a, b in zip(v["G"] + v["K"], v0["G"] + v0["K"])):
                raise ScenarioError("the baselines need a homogeneous platoon")
        num, den = v0["G"]
        if den.size != 2 or abs(den[1] / den[0] + 1.0) > 1e-12 or num.size != 1:
            raise ScenarioError("the baselines need a plant g/(z-1)")
        self.g = num[0] / den[0]
        n = len(sc["vehicles"])
        self.s, self.h, self.p, self.ts = v0["strategy"], v0["h"], v0["p"], sc["ts"]
        self.Ak, self.Ck, self.Dk = tf2ss(*v0["K"])
        self.xk = np.zeros((self.Ak.shape[0], n))
        self.yold, self.m1, self.m2 = np.zeros(n), np.zeros(n), np.zeros(n)
        self.rng = np.random.default_rng(seed)

    def speeds(self, y):
        """Positions of leader and followers (paper frame) -> the followers' speed commands."""
        own, pred = y[1:], y[:-1]
        th = (self.rng.random(own.size) < self.p).astype(float)
        w = (1 + self.h) * own - self.h * self.yold
        zeta = pred - w
        if self.s == "hold-error-and-control":
            ehat = th * (zeta - self.m1) + self.m1
            u = self.Ck @ self.xk
            uin = th * (u - self.m2) + self.m2
            self.m1, self.m2, e = ehat, u, ehat
        else:
            if self.s == "zero-error":
                e = th * zeta
            elif self.s == "zero-measurement":
                e = th * pred - w
            elif self.s == "hold-measurement":
                self.m1 = th * (pred - self.m1) + self.m1
                e = self.m1 - w
            else:
                eta = 2 * self.m1 - self.m2
                yhat = th * (pred - eta) + eta
                self.m1, self.m2 = yhat, self.m1
                e = yhat - w
            uin = self.Ck @ self.xk + self.Dk * e
        new = self.Ak[0] @ self.xk + e if self.xk.shape[0] else None
        if self.xk.shape[0] > 1:
            self.xk[1:] = self.xk[:-1]
        if new is not None:
            self.xk[0] = new
        self.yold = own
        return np.maximum(self.g * uin / self.ts, 0.0)


def scene_config(path):
    with open(path, "rb") as fh:
        doc = tomllib.load(fh)
    sumo = doc["sumo"]
    here = os.path.dirname(os.path.abspath(path))
    net = os.path.join(here, sumo["net"])
    # Formed in motion (`[platoon] start = "cruise"`): inserted at the leader's speed with the
    # spacing policy's gaps min_gap + h v, as `platoon cosim` does.
    cruise = doc.get("platoon", {}).get("start", "rest") == "cruise"
    ld = doc["leader"]
    v0 = float(ld.get("speed", ld.get("initial_speed", 0.0))) if cruise else 0.0
    members = [Member("leader", 5.0, 0.0)]
    k = 1
    for v in doc["vehicles"]:
        for _ in range(v.get("count", 1)):
            gap = float(v.get("min_gap", 2.0))
            start_gap = gap + float(v.get("headway", 0.0)) * v0 if cruise else None
            members.append(Member(f"f{k}", float(v.get("length", 5.0)), gap, start_gap))
            k += 1
    vt = sumo.get("vtype", {})
    return SceneConfig(net=net, route=list(sumo["route"]), members=members, step_length=float(doc["step_length"]),
                       depart_pos=float(sumo["depart_pos"]), seed=int(doc.get("channels", {}).get("seed", 1)),
                       routes=[os.path.join(here, r) for r in sumo.get("routes", [])],
                       additional=[os.path.join(here, a) for a in sumo.get("additional", [])],
                       depart_lane=int(sumo.get("depart_lane", 0)),
                       respect_limits=bool(sumo.get("respect_limits", False)),
                       vtype={k: float(v) for k, v in vt.items()},
                       leader_driven_by_sumo=doc["leader"].get("driven_by") == "sumo", depart_speed=v0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--loop", choices=("traci", "traci-subscribe", "libsumo", "floor"), required=True)
    ap.add_argument("--steps", type=int, default=None, help="default: the scenario's")
    ap.add_argument("--runs", type=int, default=1, help="an ensemble of R runs in one SUMO")
    ap.add_argument("--batch", type=int, default=1, help="--loop floor: copies of the scene per SUMO")
    a = ap.parse_args(argv)
    try:
        sc = load_scenario(a.scenario)
        Law(sc)  # checks the platoon
        cfg = scene_config(a.scenario)
    except (ScenarioError, OSError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    steps = a.steps or sc["steps"]
    # A leader driven by SUMO gets no command (NaN: the bridge's convention).
    leader_v = None if cfg.leader_driven_by_sumo else (sc["leader"][1] if sc["leader"][0] == "speed" else 0.0)
    if a.loop == "floor":
        return floor(cfg, a.runs, max(1, a.batch), steps, leader_v)
    scene = Scene(config=cfg, traci=a.loop != "libsumo")
    t_start = time.perf_counter()
    try:
        for r in range(a.runs):
            if r:
                scene.reload()
            law = Law(sc, seed=1 + r)
            lat = drive(scene, law, steps, leader_v, subscribe=a.loop == "traci-subscribe")
    finally:
        scene.close()
    seconds = time.perf_counter() - t_start
    n = len(scene.ids)
    if a.runs > 1:
        print(json.dumps(dict(loop=a.loop, vehicles=n, runs=a.runs, steps=steps, seconds=seconds,
                              run_steps_per_second=a.runs * steps / seconds,
                              vehicle_steps_per_second=n * a.runs * steps / seconds)))
        return 0
    lat = np.array(lat[1:], dtype=float)  # the first step warms caches
    print(json.dumps(dict(loop=a.loop, vehicles=n, steps=int(lat.size), median_us=float(np.median(lat)) / 1e3,
                          p99_us=float(np.percentile(lat, 99)) / 1e3,
                          vehicle_steps_per_second=n * lat.size / (lat.sum() / 1e9))))
    return 0


def floor(cfg, runs, batch, steps, leader_v):
    """--loop floor (module doc). Every vehicle is commanded the leader's speed (0 where SUMO
    drives the leader), so the copies move as one block and nothing departs."""
    from platoon_bridge.batch import Batch
    from platoon_bridge.scene import _raw

    speed = leader_v or 0.0
    t_start = time.perf_counter()
    step_ns = []
    done = 0
    while done < runs:
        b = min(batch, runs - done)
        with Batch(config=cfg, runs=list(range(done, done + b))) as bt:
            bt.insert()
            sim = bt.sim
            ids = [vid for c in bt.copies for vid in c.ids]
            set_speed, get_distance, get_speed = (_raw(sim, n) for n in ("setSpeed", "getDistance", "getSpeed"))
            for _ in range(steps):
                t0 = time.perf_counter_ns()
                for v in ids:
                    set_speed(v, speed)
                sim.simulationStep()
                for v in ids:
                    get_distance(v)
                    get_speed(v)
                step_ns.append(time.perf_counter_ns() - t0)
        done += b
    seconds = time.perf_counter() - t_start
    n = len(cfg.members)
    print(json.dumps(dict(loop="floor", vehicles=n, runs=runs, batch=batch, steps=steps, seconds=seconds,
                          step_median_us=float(np.median(step_ns)) / 1e3,
                          run_steps_per_second=runs * steps / seconds,
                          vehicle_steps_per_second=n * runs * steps / seconds)))
    return 0


def drive(scene, law, steps, leader_v, subscribe):
    """One run: the platoon inserted at rest, then `steps` steps of the control law. Returns
    the time of each step [ns]."""
    scene.insert()
    sim, ids = scene.sim, scene.ids
    offset = np.array(scene.start_offset)
    start = None
    veh = sim.vehicle
    if subscribe:
        import traci.constants as tc
        for v in ids:
            veh.subscribe(v, [tc.VAR_DISTANCE])
    lat = []
    for _ in range(steps):
        t0 = time.perf_counter_ns()
        if subscribe:
            res = veh.getAllSubscriptionResults()
            d = np.array([res[v][tc.VAR_DISTANCE] for v in ids])
        else:
            d = np.array([veh.getDistance(v) for v in ids])
        pos = offset + d
        if start is None:
            start = pos.copy()
        speeds = law.speeds(pos - start)
        if leader_v is not None:
            veh.setSpeed(ids[0], leader_v)
        for v, s in zip(ids[1:], speeds.tolist()):
            veh.setSpeed(v, s)
        sim.simulationStep()
        lat.append(time.perf_counter_ns() - t0)
    return lat


if __name__ == "__main__":
    sys.exit(main())
