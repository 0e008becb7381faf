#!/usr/bin/env python3
"""numpy dense baseline of `platoon bench`: the paper's Theorem 1 verdict as a researcher would
compute it, from the dense matrices of Lemma 1.

    python tools/numpy_dense_mss.py LEMMA1.json

LEMMA1.json holds the matrices that `platoon bench` exports for one platoon: `a` (A), `cal_b`
(calB), `c_v` (C_v), row-major, and `p_theta_v` (vec P_Theta). The script forms
A kron A + Delta, Delta = (calB kron calB) diag(vec P_Theta) (C_v kron C_v), and computes
rho(A) and rho(A kron A + Delta) with numpy.linalg.eigvals. Prints one line of JSON:
states, rho_mean, rho_variance, seconds (forming the operator and both eigenvalue problems).
"""
import json
import os
import sys
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "2")

import numpy as np  # noqa: E402


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    with open(argv[0]) as fh:
        d = json.load(fh)
    mat = lambda m: np.array(m["data"], dtype=float).reshape(m["rows"], m["cols"])  # noqa: E731
    a, cal_b, c_v = mat(d["a"]), mat(d["cal_b"]), mat(d["c_v"])
    p = np.array(d["p_theta_v"], dtype=float)
    t0 = time.perf_counter()
    delta = np.kron(cal_b, cal_b) @ np.diag(p) @ np.kron(c_v, c_v)
    op = np.kron(a, a) + delta
    rho_mean = float(np.max(np.abs(np.linalg.eigvals(a))))
    rho_variance = float(np.max(np.abs(np.linalg.eigvals(op))))
    seconds = time.perf_counter() - t0
    print(json.dumps(dict(states=a.shape[0], rho_mean=rho_mean, rho_variance=rho_variance, seconds=seconds)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
