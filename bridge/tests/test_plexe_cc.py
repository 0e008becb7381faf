"""SUMO's own Plexe controllers (the car-following model ``CC``, ``MSCFModel_CC``) against an
exact replica of what its source says they do (docs/research/plexe-cc.md), with lossy beacons;
and CONSENSUS, whose held beacons SUMO extrapolates by their age (the second test).

A leader under ACC, then CACC (its predecessor is the leader: one beacon, one outcome), CACC,
PLOEG and FLATBED, at 0.1 s steps on the straight road. Each step every follower's beacons
(the predecessor's, and the leader's where it uses one) arrive with probability 0.8, relayed
as Plexe's applications do (``ccsa`` read, ``ccpsa``/``cclsa`` set); a lost beacon is not set,
so SUMO holds the last one. From each step's logged state and the beacons each follower holds,
the replica computes the next state, and it must equal SUMO's to the bit. This pins the facts
issue 35's presets are built on: the control laws and their defaults, which signals come from
the beacons and which from the radar, the first-order engine lag, the caps, and the hold.
"""

import math
import multiprocessing
import random
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import libsumo as t
import sumo  # noqa: F401  (it points SUMO_HOME at the package, before SUMO starts)

ROOT = Path(__file__).resolve().parents[2]
NET = str(ROOT / "sumo_scenarios" / "straight" / "straight.net.xml")
P = "carFollowModel."
DT, TAU = 0.1, 0.5
ALPHA = DT / (TAU + DT)
ACCEL, DECEL, MAXSPEED, LENGTH, MINGAP = 2.5, 9.0, 50.0, 4.0, 1.5
# Plexe's defaults (MSCFModel_CC.cpp, CC_VehicleVariables.cpp).
C1, XI, WN = 0.5, 1.0, 0.2
A1, A2 = 1 - C1, C1
A3 = -(2 * XI - C1 * (XI + math.sqrt(XI * XI - 1))) * WN
A4 = -(XI + math.sqrt(XI * XI - 1)) * WN * C1
A5 = -WN * WN
SPACING = 5.0
PH, PKP, PKD = 0.5, 0.2, 0.7
FKA, FKV, FKP, FH, FD = 2.4, 0.6, 12.0, 4.0, 5.0
KP, CC_ACCEL, CC_DECEL = 1.0, 1.5, 1.5

# (id, controller code, predecessor, uses the leader's beacon)
PLATOON = [
    ("v0", 1, None, False),  # ACC
    ("v1", 2, "v0", True),  # CACC
    ("v2", 2, "v1", True),  # CACC
    ("v3", 4, "v2", False),  # PLOEG
    ("v4", 6, "v3", True),  # FLATBED
]
STEPS = 400
# Every option these runs rely on, given: libsumo keeps options of an earlier start in the same
# process (another test's) where a start does not set them.
QUIET = [
    "--no-step-log",
    "true",
    "--collision.action",
    "warn",
    "--time-to-teleport",
    "-1",
    "--step-method.ballistic",
    "false",
    "--begin",
    "0",
]
LEADER_DS = [(0.0, 25.0), (10.0, 15.0), (25.0, 28.0)]  # the leader's desired speed from t


def beacon_fields(ccsa):
    """``ccsa`` is speed:acc:u:x:y:time:vx:vy:angle; ``ccpsa``/``cclsa`` take
    speed:acc:x:y:time:u:vx:vy:angle."""
    s, a, u, x, y, tm, vx, vy, ang = ccsa.split(":")
    return f"{s}:{a}:{x}:{y}:{tm}:{u}:{vx}:{vy}:{ang}", {"s": float(s), "a": float(a), "u": float(u)}


ROUTES = f"""<routes>
  <vType id="cc" carFollowModel="CC" accel="{ACCEL}" decel="{DECEL}" length="{LENGTH}" minGap="{MINGAP}"
         maxSpeed="{MAXSPEED}" speedFactor="1" speedDev="0" sigma="0" tauEngine="{TAU}" lanesCount="1"/>
  <route id="r" edges="road"/>
</routes>
"""


def fresh(run, *args):
    """``run(*args)`` in a process of its own: libsumo in a process that has loaded other
    simulators' libraries (the ns-3 tests', through cppyy) runs CONSENSUS differently, so each
    SUMO here starts clean."""
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        return pool.submit(run, *args).result(timeout=300)


def leader_ds(time):
    return [d for t0, d in LEADER_DS if time >= t0 - 1e-9][-1]


def run_sumo(tmp_path, seed):
    """SUMO's platoon, logged per step: the state (x, v, a) of every vehicle, its speed
    factor, and the beacons each follower holds after that step's deliveries."""
    rng = random.Random(seed)
    routes = tmp_path / "cc.rou.xml"
    routes.write_text(ROUTES)
    t.start(["sumo", "-n", NET, "-r", str(routes), "--step-length", str(DT), *QUIET])
    try:
        # Standing 5 m (CACC's spacing) apart at 20 m/s, PLOEG's follower at 2 + 0.5 v.
        x, gaps = 3000.0, {"v1": 5.0, "v2": 5.0, "v3": 12.0, "v4": 5.0}
        for vid, _, _, _ in PLATOON:
            x -= 0.0 if vid == "v0" else LENGTH + MINGAP + gaps[vid]
            t.vehicle.add(vid, "r", typeID="cc", departPos=str(x), departSpeed="20")
        t.simulationStep()
        for vid, code, _, _ in PLATOON:
            t.vehicle.setParameter(vid, P + "ccds", str(leader_ds(0.0) if code == 1 else 40.0))
            t.vehicle.setParameter(vid, P + "ccac", str(code))
            # An unknown key is ignored silently: read back what matters.
            assert t.vehicle.getParameter(vid, P + "ccac") == str(code)
        held = {vid: {} for vid, *_ in PLATOON}
        log = []
        for k in range(STEPS):
            time = t.simulation.getTime()
            t.vehicle.setParameter("v0", P + "ccds", str(leader_ds(time)))
            sa = {vid: beacon_fields(t.vehicle.getParameter(vid, P + "ccsa")) for vid, *_ in PLATOON}
            for vid, _, pred, uses_leader in PLATOON:
                if pred is None:
                    continue
                got_pred = rng.random() < 0.8
                # The first follower's predecessor is the leader: one beacon, one outcome.
                got_leader = got_pred if pred == "v0" else rng.random() < 0.8
                if got_pred:
                    t.vehicle.setParameter(vid, P + "ccpsa", sa[pred][0])
                    held[vid]["pred"] = sa[pred][1]
                if uses_leader and got_leader:
                    t.vehicle.setParameter(vid, P + "cclsa", sa["v0"][0])
                    held[vid]["leader"] = sa["v0"][1]
            log.append(
                {
                    "time": time,
                    "state": {
                        vid: (
                            t.vehicle.getLanePosition(vid),
                            t.vehicle.getSpeed(vid),
                            t.vehicle.getAcceleration(vid),
                        )
                        for vid, *_ in PLATOON
                    },
                    "speed_factor": {vid: t.vehicle.getSpeedFactor(vid) for vid, *_ in PLATOON},
                    "held": {vid: dict(h) for vid, h in held.items()},
                }
            )
            t.simulationStep()
        return log
    finally:
        t.close()


def replica_step(state, u_prev, held, inited, ds, lane_max):
    """One SUMO step of every CC vehicle, as MSCFModel_CC and MSVehicle do it (Euler)."""
    out, u_new = {}, {}
    for vid, code, pred, _ in PLATOON:
        x, v, a = state[vid]
        gap = math.inf if pred is None else state[pred][0] - LENGTH - x - MINGAP
        if code == 1:
            uc = min(CC_ACCEL, max(-CC_DECEL, -KP * (v - ds[vid])))
        elif not inited[vid]:
            uc = 0.0
        elif code == 2:
            f, ldr = held[vid]["pred"], held[vid]["leader"]
            uc = A1 * f["u"] + A2 * ldr["u"] + A3 * (v - f["s"]) + A4 * (v - ldr["s"]) + A5 * (-gap + SPACING)
        elif code == 4:
            f, vp = held[vid]["pred"], state[pred][1]  # PLOEG: the radar's speed
            uc = (
                u_prev[vid]
                + (1 / PH * (-u_prev[vid] + PKP * (gap - (2 + PH * v)) + PKD * (vp - v - PH * a) + f["u"]))
                * DT
            )
        else:
            f, ldr = held[vid]["pred"], held[vid]["leader"]
            uc = -FKA * a + FKV * (f["s"] - v) + FKP * (gap - FD - FH * (v - ldr["s"]))
        vv = max(0.0, v + uc * DT)
        lm = max(lane_max[vid], max(v - DECEL * DT, 0.0))
        v_pos = min(v + ACCEL * DT, lm, vv)
        u = (v_pos - v) / DT
        ae = min(ACCEL, max(-DECEL, ALPHA * u + (1 - ALPHA) * a))
        vn = max(0.0, v + ae * DT)
        out[vid] = (x + vn * DT, vn, (vn - v) / DT)
        u_new[vid] = u
    return out, u_new


def test_sumo_cc_equals_the_replica_with_lossy_beacons(tmp_path):
    log = fresh(run_sumo, tmp_path, 7)
    u_prev = {vid: 0.0 for vid, *_ in PLATOON}
    worst, held_steps = 0.0, 0
    for k in range(len(log) - 1):
        now, nxt = log[k], log[k + 1]
        inited = {
            vid: "pred" in now["held"][vid] and (code == 4 or "leader" in now["held"][vid])
            for vid, code, *_ in PLATOON
        }
        ds = {vid: leader_ds(now["time"]) if code == 1 else 40.0 for vid, code, *_ in PLATOON}
        # The lane cap: the vType's top speed, or the speed factor that the previous step's
        # desired speed set (the insertion's before the first controlled step).
        lane = {vid: min(MAXSPEED, 50.0 * now["speed_factor"][vid]) for vid, *_ in PLATOON}
        out, u_prev = replica_step(now["state"], u_prev, now["held"], inited, ds, lane)
        for vid, *_ in PLATOON:
            worst = max(worst, *(abs(a - b) for a, b in zip(out[vid], nxt["state"][vid], strict=True)))
            assert out[vid] == nxt["state"][vid], (k, vid, out[vid], nxt["state"][vid])
        held_steps += sum(
            1 for vid, *_ in PLATOON[1:] if k > 0 and now["held"][vid] == log[k - 1]["held"][vid]
        )
    assert worst == 0.0
    # Not vacuous: beacons were lost and held, and the platoon moved through the leader's changes.
    assert held_steps > 20, held_steps
    speeds = [step["state"]["v4"][1] for step in log]
    assert max(speeds) - min(speeds) > 5.0


# CONSENSUS (ccac 5) behind an ACC leader: Plexe's defaults (CC_VehicleVariables.cpp), which
# TraCI cannot change. Row i of L hears the leader and the predecessor.
CONSENSUS = ["c0", "c1", "c2", "c3"]
CB, CH = 1800.0, 0.8
CK = {1: {0: 460.0}, 2: {0: 80.0, 1: 860.0}, 3: {0: 80.0, 2: 860.0}}


def run_consensus(tmp_path, seed):
    """SUMO's CONSENSUS platoon, logged per step: the state of every vehicle, its 2-D front
    position, and the beacons (``ccvd``) each follower holds after that step's deliveries, each
    delivered with probability 0.8 and otherwise held by SUMO with its old time stamp."""
    rng = random.Random(seed)
    routes = tmp_path / "cc.rou.xml"
    routes.write_text(ROUTES)
    t.start(["sumo", "-n", NET, "-r", str(routes), "--step-length", str(DT), *QUIET])
    try:
        # Front to front: the length, SUMO's hard-coded 15 m and h v_0 apart at 20 m/s.
        x = 3000.0
        for i, vid in enumerate(CONSENSUS):
            x -= 0.0 if i == 0 else LENGTH + 15.0 + CH * 20.0
            t.vehicle.add(vid, "r", typeID="cc", departPos=str(x), departSpeed="20")
        t.simulationStep()
        t.vehicle.setParameter("c0", P + "ccds", str(leader_ds(0.0)))
        t.vehicle.setParameter("c0", P + "ccac", "1")
        for i, vid in enumerate(CONSENSUS[1:], start=1):
            t.vehicle.setParameter(vid, P + "ccds", "40")
            t.vehicle.setParameter(vid, P + "ccvp", str(i))
            t.vehicle.setParameter(vid, P + "ccps", str(len(CONSENSUS)))
            t.vehicle.setParameter(vid, P + "ccac", "5")
            assert t.vehicle.getParameter(vid, P + "ccac") == "5"
        held = {vid: {} for vid in CONSENSUS}
        log = []
        for _ in range(STEPS):
            time = t.simulation.getTime()
            t.vehicle.setParameter("c0", P + "ccds", str(leader_ds(time)))
            sa = {vid: t.vehicle.getParameter(vid, P + "ccsa").split(":") for vid in CONSENSUS}
            for i, vid in enumerate(CONSENSUS[1:], start=1):
                for j, other in enumerate(CONSENSUS):
                    if j == i or rng.random() >= 0.8:
                        continue
                    s, a, u, bx, by, tm, vx, vy, ang = sa[other]
                    value = ":".join([str(j), s, a, bx, by, tm, str(LENGTH), u, vx, vy, ang])
                    t.vehicle.setParameter(vid, P + "ccvd", value)
                    held[vid][j] = {"s": float(s), "x": float(bx), "y": float(by), "tm": float(tm)}
                    held[vid][j].update(vx=float(vx), vy=float(vy))
            log.append(
                {
                    "time": time,
                    "state": {
                        vid: (
                            t.vehicle.getLanePosition(vid),
                            t.vehicle.getSpeed(vid),
                            t.vehicle.getAcceleration(vid),
                        )
                        for vid in CONSENSUS
                    },
                    "front": {vid: t.vehicle.getPosition(vid) for vid in CONSENSUS},
                    "speed_factor": {vid: t.vehicle.getSpeedFactor(vid) for vid in CONSENSUS},
                    "held": {vid: {j: dict(b) for j, b in h.items()} for vid, h in held.items()},
                }
            )
            t.simulationStep()
        return log
    finally:
        t.close()


def consensus_command(i, v, front, held, time):
    """SUMO's ``_consensus`` (MSCFModel_CC.cpp): the beacons extrapolated by their age to the
    time of actuation, the ego front by one step of its speed."""
    now = (round(time * 1000) + 100) / 1000.0
    ex, ey = front[0] + v * DT, front[1]
    spd0 = held[0]["s"]

    def desired(j):
        lo, hi = (j, i - 1) if j < i else (i, j - 1)
        d = sum(CH * spd0 + LENGTH + 15.0 for _ in range(lo, hi + 1))
        return d if j < i else -d

    d_i = len(CK[i])
    des = -sum(k * desired(j) for j, k in CK[i].items()) / d_i
    act = 0.0
    for j, k in CK[i].items():
        b = held[j]
        age = now - b["tm"]
        ox, oy = b["x"] + age * b["vx"], b["y"] + age * b["vy"]
        act -= k * math.hypot(ex - ox, ey - oy) * ((j > i) - (j < i))
    return (-CB * (v - spd0) + des + act / d_i) / 1000.0


def test_sumo_consensus_equals_the_replica_with_lossy_beacons(tmp_path):
    """CONSENSUS with 20 % of ``ccvd`` beacons lost: SUMO holds a lost beacon with its old time
    stamp and extrapolates it by its age, as the replica (and ``plexe::consensus``, which
    carries the extrapolation as a memory per link) does; to the bit."""
    log = fresh(run_consensus, tmp_path, 11)
    worst, aged = 0.0, 0
    for k in range(len(log) - 1):
        now, nxt = log[k], log[k + 1]
        for i, vid in enumerate(CONSENSUS):
            x, v, a = now["state"][vid]
            if i == 0:
                uc = min(CC_ACCEL, max(-CC_DECEL, -KP * (v - leader_ds(now["time"]))))
            elif len(now["held"][vid]) < len(CONSENSUS) - 1:
                uc = 0.0
            else:
                uc = consensus_command(i, v, now["front"][vid], now["held"][vid], now["time"])
                aged += sum(1 for j in CK[i] if now["held"][vid][j]["tm"] < now["time"] - 1e-9)
            lane_max = min(MAXSPEED, 50.0 * now["speed_factor"][vid])
            vv = max(0.0, v + uc * DT)
            lm = max(lane_max, max(v - DECEL * DT, 0.0))
            v_pos = min(v + ACCEL * DT, lm, vv)
            u = (v_pos - v) / DT
            ae = min(ACCEL, max(-DECEL, ALPHA * u + (1 - ALPHA) * a))
            vn = max(0.0, v + ae * DT)
            out = (x + vn * DT, vn, (vn - v) / DT)
            worst = max(worst, *(abs(p - q) for p, q in zip(out, nxt["state"][vid], strict=True)))
            assert out == nxt["state"][vid], (k, vid, out, nxt["state"][vid])
    assert worst == 0.0
    # Not vacuous: beacons were used at an age above one step, and the platoon moved.
    assert aged > 50, aged
    speeds = [step["state"]["c3"][1] for step in log]
    assert max(speeds) - min(speeds) > 5.0
