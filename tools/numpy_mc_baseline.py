#!/usr/bin/env python3
"""numpy Monte Carlo baseline for a platoon over lossy V2V channels.

"What a researcher would write": the platoon is simulated directly from the strategy
equations of section 2.2.1 of Gordon, Vargas and Peters (not from the F_i matrices of
Lemma 1), vectorised over runs (every signal is an array of shape (runs,)), with Python
loops over steps and vehicles. numpy and the standard library only.

    python tools/numpy_mc_baseline.py SCENARIO.toml --runs R [--steps K] [--seed S]
                                      [--json OUT.json] [--m4] [--style tuned|plain]

Two styles of the same model and the same statistics (mean and variance per step and
vehicle), both vectorised over runs:
- tuned (default): preallocated arrays, in-place `out=` operations, copies under masks.
- plain: the equations written as they read, `theta * (e - ehat) + ehat`, with full matrix
  products `A @ x + B * e` and `zeta.mean()`, `zeta.var(ddof=1)`: how most numpy code looks.

Prints one line of JSON to stdout: runs, steps, vehicles, seconds (wall time of the
simulation loop only, time.perf_counter) and vehicle_steps_per_second
= runs*(steps+1)*vehicles/seconds. With --json it also writes the per-(step, vehicle)
sample mean and sample variance (ddof=1) of zeta_i over the runs. With --m4 (validation
only, off by default so it does not enter the timing) it also accumulates the sample fourth
central moment, which gives the standard error of the sample variance.

Model, per vehicle i = 1..N, at step k (all states and memories start at zero):
    y_i(k)   = C_G x_G(k)                          (plant strictly proper)
    w_i(k)   = (1+h) y_i(k) - h y_i(k-1),          h = headway / step_length
    zeta_i   = y_{i-1}(k) - w_i(k)                 (true positions; y_0 = leader)
    strategy -> controller input e:
      zero-error               e = theta (y_{i-1} - w)
      hold-error-and-control   ehat = theta (e - ehat(k-1)) + ehat(k-1), e = y_{i-1} - w
      zero-measurement         yhat = theta y_{i-1};                         e = yhat - w
      hold-measurement         yhat = theta y_{i-1} + (1-theta) yhat(k-1);  e = yhat - w
      extrapolate-measurement  yhat = theta y_{i-1} + (1-theta)(2 yhat(k-1) - yhat(k-2))
    u = K[e] (controllable canonical form, x_K+ = A_K x_K + B_K e, u = C_K x_K + D_K e)
    hold-error-and-control: uhat = theta (u - u(k-1)) + u(k-1), plant input uhat
    otherwise plant input u;  x_G+ = A_G x_G + B_G u_in.
Since theta is 0 or 1, "theta a + (1-theta) b" is evaluated as np.where(theta, a, b), which
is the same number (and exact).

Channels: independent, theta_i ~ Bernoulli(p_i) per link, step and run; or common-shock,
theta_i = S b_i with S ~ Bernoulli(shock) shared by all links at a step and b_i ~
Bernoulli(p_i / shock). Random numbers: numpy.random.default_rng(seed).
"""
import argparse
import json
import os
import sys
import time
import tomllib

# The per-step operations are small (arrays of `runs` doubles, (n, runs) matrix-vector
# products): multi-threaded BLAS only adds synchronisation and makes the timing erratic on
# a shared machine, so run single-threaded unless the caller says otherwise.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

STRATEGIES = ("hold-error-and-control", "zero-error", "hold-measurement",
              "zero-measurement", "extrapolate-measurement")


class ScenarioError(Exception):
    pass


# ---------------------------------------------------------------------------
# scenario parsing
# ---------------------------------------------------------------------------

def _check_keys(table, allowed, where, unsupported=()):
    for key in table:
        if key in unsupported:
            raise ScenarioError("%s: field '%s' is valid in the scenario format but not supported "
                                "by this baseline" % (where, key))
        if key not in allowed:
            raise ScenarioError("%s: unknown field '%s' (allowed: %s)" % (where, key, ", ".join(allowed)))


def _number(table, key, where, required=True, default=None):
    if key not in table:
        if required:
            raise ScenarioError("%s: missing field '%s'" % (where, key))
        return default
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError("%s: field '%s' must be a number" % (where, key))
    return float(v)


def _roots_to_poly(roots, where):
    poly = np.array([1.0 + 0j])
    for r in roots:
        if isinstance(r, list):
            if len(r) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in r):
                raise ScenarioError("%s: a complex root is [re, im]" % where)
            c = complex(r[0], r[1])
            poly = np.polymul(poly, np.polymul([1, -c], [1, -c.conjugate()]))
        elif isinstance(r, (int, float)) and not isinstance(r, bool):
            poly = np.polymul(poly, [1, -float(r)])
        else:
            raise ScenarioError("%s: a root is a number or [re, im]" % where)
    return poly.real.astype(float)


def parse_tf(t, where):
    """Transfer function table -> (num, den) coefficient arrays, descending powers of z."""
    if not isinstance(t, dict):
        raise ScenarioError("%s: a transfer function is a table" % where)
    if "num" in t or "den" in t:
        _check_keys(t, ("num", "den"), where)
        if "num" not in t or "den" not in t:
            raise ScenarioError("%s: needs both 'num' and 'den'" % where)
        num = np.array([float(x) for x in t["num"]]); den = np.array([float(x) for x in t["den"]])
    else:
        _check_keys(t, ("zeros", "poles", "gain"), where)
        for key in ("zeros", "poles", "gain"):
            if key not in t:
                raise ScenarioError("%s: missing field '%s'" % (where, key))
        num = _number(t, "gain", where) * _roots_to_poly(t["zeros"], where + ".zeros")
        den = _roots_to_poly(t["poles"], where + ".poles")
    num = np.trim_zeros(num, "f"); den = np.trim_zeros(den, "f")
    if den.size == 0:
        raise ScenarioError("%s: zero denominator" % where)
    if num.size == 0:
        num = np.array([0.0])
    if num.size > den.size:
        raise ScenarioError("%s: transfer function is not proper" % where)
    return num, den


def tf2ss(num, den):
    """Controllable canonical form of num/den (as scipy.signal.tf2ss):
    x+ = A x + B u, y = C x + D u with A companion (first row -a), B = e1."""
    a = np.asarray(den, float) / den[0]
    b = np.concatenate([np.zeros(den.size - num.size), np.asarray(num, float) / den[0]])
    n = den.size - 1
    D = b[0]
    C = b[1:] - a[1:] * b[0]
    A = np.zeros((n, n))
    if n:
        A[0] = -a[1:]
        A[1:, :-1] = np.eye(n - 1)
    return A, C, D   # B = e1


def load_scenario(path):
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("%s: TOML error: %s" % (path, exc))
    w = path
    # `expect` (what `platoon check` compares with) and `sumo` (the road scene) do not change the
    # linear model this script simulates: read as they are and set aside.
    _check_keys(doc, ("name", "description", "step_length", "steps", "leader", "vehicles", "channels", "sumo",
                      "expect", "platoon"), w)
    # `[platoon] start`: read here; this script simulates the start from rest only (main refuses
    # a cruise start, whose equilibrium states it does not compute).
    pl = doc.get("platoon", {})
    _check_keys(pl, ("start",), w + ": [platoon]")
    start = pl.get("start", "rest")
    if start not in ("rest", "cruise"):
        raise ScenarioError('%s: [platoon] start must be "rest" or "cruise", got %r' % (w, start))
    for key in ("name", "step_length", "steps", "leader", "vehicles"):
        if key not in doc:
            raise ScenarioError("%s: missing field '%s'" % (w, key))
    ts = _number(doc, "step_length", w)
    if ts <= 0:
        raise ScenarioError("%s: step_length must be > 0" % w)
    steps = doc["steps"]
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ScenarioError("%s: steps must be an integer >= 1" % w)

    # leader
    ld = doc["leader"]; wl = w + ": [leader]"
    if not isinstance(ld, dict):
        raise ScenarioError("%s: must be a table" % wl)
    # driven_by = "sumo" (co-simulation only): the linear model keeps the nominal speed.
    _check_keys(ld, ("speed", "initial_speed", "segments", "driven_by"), wl)
    if "speed" in ld:
        if "segments" in ld or "initial_speed" in ld:
            raise ScenarioError("%s: give either 'speed' or 'initial_speed'/'segments'" % wl)
        leader = ("speed", _number(ld, "speed", wl))
        if leader[1] < 0:
            raise ScenarioError("%s: speed must be >= 0" % wl)
    elif "segments" in ld:
        segs = []
        last = -np.inf
        for j, s in enumerate(ld["segments"]):
            ws = "%s.segments[%d]" % (wl, j)
            _check_keys(s, ("until", "accel"), ws)
            u, acc = _number(s, "until", ws), _number(s, "accel", ws)
            if u <= last:
                raise ScenarioError("%s: 'until' must be strictly increasing" % ws)
            last = u; segs.append((u, acc))
        leader = ("segments", _number(ld, "initial_speed", wl, required=False, default=0.0), segs)
    else:
        raise ScenarioError("%s: needs 'speed' or 'segments'" % wl)

    # vehicles
    if not isinstance(doc["vehicles"], list) or not doc["vehicles"]:
        raise ScenarioError("%s: needs at least one [[vehicles]]" % w)
    vehicles = []
    for j, v in enumerate(doc["vehicles"]):
        wv = "%s: vehicles[%d]" % (w, j)
        _check_keys(v, ("count", "plant", "controller", "headway", "strategy", "p", "length", "min_gap"), wv,
                    unsupported=("gain_schedule_window", "custom"))
        for key in ("plant", "controller", "headway", "strategy", "p"):
            if key not in v:
                raise ScenarioError("%s: missing field '%s'" % (wv, key))
        count = v.get("count", 1)
        if not isinstance(count, int) or isinstance(count, bool) or count < 1:
            raise ScenarioError("%s: count must be an integer >= 1" % wv)
        G = parse_tf(v["plant"], wv + ".plant"); K = parse_tf(v["controller"], wv + ".controller")
        if G[0].size >= G[1].size:
            raise ScenarioError("%s.plant: must be strictly proper" % wv)
        strat = v["strategy"]
        if strat == "custom":
            raise ScenarioError("%s: strategy 'custom' is not supported by this baseline" % wv)
        if strat not in STRATEGIES:
            raise ScenarioError("%s: unknown strategy '%s' (one of %s)" % (wv, strat, ", ".join(STRATEGIES)))
        if strat == "hold-error-and-control" and K[0].size >= K[1].size and abs(K[0][0]) > 0:
            raise ScenarioError("%s.controller: must be strictly proper for hold-error-and-control" % wv)
        hw = _number(v, "headway", wv); p = _number(v, "p", wv)
        if hw < 0:
            raise ScenarioError("%s: headway must be >= 0" % wv)
        if not 0 < p <= 1:
            raise ScenarioError("%s: p must be in (0, 1]" % wv)
        for _ in range(count):
            vehicles.append(dict(G=G, K=K, h=hw / ts, strategy=strat, p=p))

    # channels
    ch = doc.get("channels", {}); wc = w + ": [channels]"
    _check_keys(ch, ("model", "shock", "seed", "covariance"), wc)
    model = ch.get("model", "independent")
    seed = ch.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ScenarioError("%s: seed must be an integer >= 0" % wc)
    shock = None
    if model == "independent":
        if "shock" in ch or "covariance" in ch:
            raise ScenarioError("%s: 'shock'/'covariance' only with their model" % wc)
    elif model == "common-shock":
        if "covariance" in ch:
            raise ScenarioError("%s: 'covariance' only with model = \"covariance\"" % wc)
        shock = _number(ch, "shock", wc)
        if not all(veh["p"] <= shock + 1e-15 for veh in vehicles) or shock > 1:
            raise ScenarioError("%s: common-shock requires p_i <= shock <= 1" % wc)
    elif model == "covariance":
        raise ScenarioError("%s: model 'covariance' is analysis only; it cannot be sampled" % wc)
    else:
        raise ScenarioError("%s: unknown model '%s'" % (wc, model))
    return dict(name=doc["name"], ts=ts, steps=steps, leader=leader, vehicles=vehicles,
                model=model, shock=shock, seed=seed, start=start)


def leader_trajectory(leader, ts, steps):
    k = np.arange(steps + 1)
    if leader[0] == "speed":
        return leader[1] * ts * k.astype(float)
    _, v, segs = leader
    y = np.zeros(steps + 1)
    for j in range(steps):
        t = j * ts
        a = next((acc for (until, acc) in segs if t < until), 0.0)
        y[j + 1] = y[j] + v * ts
        v = max(0.0, v + a * ts)
    return y


# ---------------------------------------------------------------------------
# Monte Carlo
# ---------------------------------------------------------------------------

def simulate(sc, runs, steps, seed, m4=False):
    """Returns mean, var (ddof=1) [and fourth central moment] of zeta, shape (steps+1, N),
    and the wall time of the simulation loop."""
    R = runs
    veh = sc["vehicles"]; N = len(veh)
    y0 = leader_trajectory(sc["leader"], sc["ts"], steps)
    p = np.array([v["p"] for v in veh])
    common = sc["model"] == "common-shock"
    thr = (p / sc["shock"] if common else p)[:, None]
    rng = np.random.default_rng(seed)

    # per-vehicle state and scratch arrays, preallocated
    V = []
    for v in veh:
        Ag, Cg, _ = tf2ss(*v["G"]); Ak, Ck, Dk = tf2ss(*v["K"])
        z = lambda: np.zeros(R)
        V.append(dict(
            s=v["strategy"], h=v["h"], hp1=1.0 + v["h"],
            Cg=Cg, ag=Ag[0], Ck=Ck, Dk=float(Dk), ak=Ak[0] if Ak.size else None,
            xg=np.zeros((Ag.shape[0], R)), xk=np.zeros((Ak.shape[0], R)),
            y=z(), yold=z(), w=z(), zeta=z(), e=z(), u=z(), uin=z(), m1=z(), m2=z(), tmp=z()))
    mean = np.zeros((steps + 1, N)); var = np.zeros((steps + 1, N))
    mom4 = np.zeros((steps + 1, N)) if m4 else None
    d = np.empty(R)

    def step_ss(x, a, C, D, inp, out):
        """Controllable canonical form (B = e1): out = C x + D inp; x <- A x + B inp."""
        if x.shape[0] == 0:          # static gain
            np.multiply(inp, D, out=out)
            return
        np.dot(C, x, out=out)
        if D != 0.0:
            out += D * inp
        new = a @ x                  # first row of A (= -a_1..-a_n) times x
        new += inp
        if x.shape[0] > 1:
            x[1:] = x[:-1]           # shift (numpy handles the overlap)
        x[0] = new

    t0 = time.perf_counter()
    for k in range(steps + 1):
        if common:
            theta = (rng.random((N, R)) < thr) & (rng.random(R) < sc["shock"])
        else:
            theta = rng.random((N, R)) < thr
        # y_i(k) = C_G x_G(k) (strictly proper plant): all outputs of step k first
        for v in V:
            np.dot(v["Cg"], v["xg"], out=v["y"])
        yprev = y0[k]                # y_{i-1}(k); the leader is deterministic
        for i, v in enumerate(V):
            th = theta[i]; y = v["y"]; w = v["w"]; zeta = v["zeta"]; e = v["e"]; s = v["s"]
            # w = (1+h) y(k) - h y(k-1);  zeta = y_{i-1} - w (true positions)
            np.multiply(y, v["hp1"], out=w)
            w -= v["h"] * v["yold"]
            np.subtract(yprev, w, out=zeta)
            uin = v["u"]
            if s == "hold-error-and-control":
                # ehat(k) = theta (e - ehat(k-1)) + ehat(k-1), e = y_{i-1} - w = zeta
                np.copyto(v["m1"], zeta, where=th)
                step_ss(v["xk"], v["ak"], v["Ck"], v["Dk"], v["m1"], v["u"])   # u = K[ehat]
                # uhat(k) = theta (u(k) - u(k-1)) + u(k-1); m2 holds u(k-1)
                uin = v["uin"]
                np.copyto(uin, v["m2"])
                np.copyto(uin, v["u"], where=th)
                v["m2"], v["u"] = v["u"], v["m2"]                              # u(k-1) <- u(k)
            else:
                if s == "zero-error":           # ehat = theta e, e = zeta
                    np.multiply(zeta, th, out=e)
                elif s == "zero-measurement":   # yhat = theta y_{i-1}; e = yhat - w
                    np.multiply(th, yprev, out=e)
                    e -= w
                elif s == "hold-measurement":   # yhat = theta y_{i-1} + (1-theta) yhat(k-1)
                    np.copyto(v["m1"], yprev, where=th)
                    np.subtract(v["m1"], w, out=e)
                else:  # extrapolate-measurement: yhat = theta y + (1-theta)(2 yhat(k-1) - yhat(k-2))
                    yh1, yh2, ext = v["m1"], v["m2"], v["tmp"]
                    np.multiply(yh1, 2.0, out=ext)
                    ext -= yh2
                    np.copyto(ext, yprev, where=th)
                    v["m1"], v["m2"], v["tmp"] = ext, yh1, yh2
                    np.subtract(ext, w, out=e)
                step_ss(v["xk"], v["ak"], v["Ck"], v["Dk"], e, uin)             # u = K[e]
            # plant: x_G <- A_G x_G + B_G u_in
            x = v["xg"]
            new = v["ag"] @ x
            new += uin
            if x.shape[0] > 1:
                x[1:] = x[:-1]
            x[0] = new
            v["yold"], v["y"] = y, v["yold"]    # y(k-1) <- y(k); y is still y_i(k) below
            # statistics of zeta over the runs (two-pass per point: accurate for large means)
            m = zeta.sum() / R
            np.subtract(zeta, m, out=d)
            mean[k, i] = m
            var[k, i] = (d @ d) / (R - 1)
            if m4:
                d *= d
                mom4[k, i] = (d @ d) / R     # mean of (zeta - mean)^4
            yprev = y
    seconds = time.perf_counter() - t0
    return mean, var, mom4, seconds


def simulate_plain(sc, runs, steps, seed):
    """The same model as `simulate`, written the plain way. Returns mean, var (ddof=1) and
    the wall time of the simulation loop."""
    R = runs
    veh = sc["vehicles"]; N = len(veh)
    y0 = leader_trajectory(sc["leader"], sc["ts"], steps)
    p = np.array([v["p"] for v in veh])
    common = sc["model"] == "common-shock"
    thr = (p / sc["shock"] if common else p)[:, None]
    rng = np.random.default_rng(seed)
    V = []
    for v in veh:
        Ag, Cg, _ = tf2ss(*v["G"]); Ak, Ck, Dk = tf2ss(*v["K"])
        Bg = np.eye(Ag.shape[0], 1); Bk = np.eye(Ak.shape[0], 1)
        V.append(dict(s=v["strategy"], h=v["h"], Ag=Ag, Bg=Bg, Cg=Cg, Ak=Ak, Bk=Bk, Ck=Ck, Dk=Dk,
                      xg=np.zeros((Ag.shape[0], R)), xk=np.zeros((Ak.shape[0], R)),
                      yold=np.zeros(R), m1=np.zeros(R), m2=np.zeros(R)))
    mean = np.zeros((steps + 1, N)); var = np.zeros((steps + 1, N))
    t0 = time.perf_counter()
    for k in range(steps + 1):
        if common:
            theta = ((rng.random((N, R)) < thr) & (rng.random(R) < sc["shock"])).astype(float)
        else:
            theta = (rng.random((N, R)) < thr).astype(float)
        ys = [v["Cg"] @ v["xg"] for v in V]
        yprev = np.full(R, y0[k])
        for i, v in enumerate(V):
            th = theta[i]; y = ys[i]; h = v["h"]
            w = (1 + h) * y - h * v["yold"]
            zeta = yprev - w
            s = v["s"]
            if s == "hold-error-and-control":
                ehat = th * (zeta - v["m1"]) + v["m1"]
                u = v["Ck"] @ v["xk"]
                uin = th * (u - v["m2"]) + v["m2"]
                v["m1"], v["m2"] = ehat, u
                e = ehat
            else:
                if s == "zero-error":
                    e = th * zeta
                elif s == "zero-measurement":
                    e = th * yprev - w
                elif s == "hold-measurement":
                    v["m1"] = th * (yprev - v["m1"]) + v["m1"]
                    e = v["m1"] - w
                else:
                    eta = 2 * v["m1"] - v["m2"]
                    yhat = th * (yprev - eta) + eta
                    v["m1"], v["m2"] = yhat, v["m1"]
                    e = yhat - w
                uin = v["Ck"] @ v["xk"] + v["Dk"] * e
            v["xk"] = v["Ak"] @ v["xk"] + v["Bk"] * e
            v["xg"] = v["Ag"] @ v["xg"] + v["Bg"] * uin
            v["yold"] = y
            mean[k, i] = zeta.mean()
            var[k, i] = zeta.var(ddof=1)
            yprev = y
    return mean, var, time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario")
    ap.add_argument("--runs", type=int, required=True)
    ap.add_argument("--steps", type=int, default=None, help="horizon K (steps 0..=K); default: the scenario's")
    ap.add_argument("--seed", type=int, default=None, help="default: [channels] seed")
    ap.add_argument("--json", dest="json_out", default=None, help="write per-(step, vehicle) mean and variance")
    ap.add_argument("--style", choices=("tuned", "plain"), default="tuned",
                    help="how the numpy code is written (see the module docstring)")
    ap.add_argument("--m4", action="store_true",
                    help="also accumulate the fourth central moment (validation; slower)")
    a = ap.parse_args(argv)
    if a.runs < 2:
        ap.error("--runs must be >= 2")
    if a.steps is not None and a.steps < 1:
        ap.error("--steps must be >= 1")
    if a.seed is not None and a.seed < 0:
        ap.error("--seed must be >= 0")
    try:
        sc = load_scenario(a.scenario)
    except (ScenarioError, OSError) as exc:
        print("error: %s" % exc, file=sys.stderr)
        return 2
    if sc["start"] != "rest":
        print('error: %s: [platoon] start = "%s": this baseline simulates the start from rest only'
              % (a.scenario, sc["start"]), file=sys.stderr)
        return 2
    steps = sc["steps"] if a.steps is None else a.steps
    seed = sc["seed"] if a.seed is None else a.seed
    N = len(sc["vehicles"])
    if a.style == "plain":
        if a.m4:
            ap.error("--m4 goes with --style tuned")
        mean, var, seconds = simulate_plain(sc, a.runs, steps, seed)
        mom4 = None
    else:
        mean, var, mom4, seconds = simulate(sc, a.runs, steps, seed, m4=a.m4)
    summary = dict(runs=a.runs, steps=steps, vehicles=N, style=a.style, seconds=seconds,
                   vehicle_steps_per_second=a.runs * (steps + 1) * N / seconds)
    if a.json_out:
        full = dict(summary, scenario=sc["name"], seed=seed, model=sc["model"],
                    variance_ddof=1, layout="[step][vehicle], steps 0..=K, vehicles 1..N",
                    mean=mean.tolist(), variance=var.tolist())
        if mom4 is not None:
            full["m4"] = mom4.tolist()
        with open(a.json_out, "w") as fh:
            json.dump(full, fh)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
