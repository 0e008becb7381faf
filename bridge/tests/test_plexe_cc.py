"""SUMO's own Plexe controllers (the car-following model ``CC``, ``MSCFModel_CC``) against an
exact replica of what its source says they do (docs/research/plexe-cc.md), with lossy beacons.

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
import random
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


def leader_ds(time):
    return [d for t0, d in LEADER_DS if time >= t0 - 1e-9][-1]


def run_sumo(tmp_path, seed):
    """SUMO's platoon, logged per step: the state (x, v, a) of every vehicle, its speed
    factor, and the beacons each follower holds after that step's deliveries."""
    rng = random.Random(seed)
    routes = tmp_path / "cc.rou.xml"
    routes.write_text(ROUTES)
    t.start(["sumo", "-n", NET, "-r", str(routes), "--step-length", str(DT), "--no-step-log", "true"])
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
    log = run_sumo(tmp_path, seed=7)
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
