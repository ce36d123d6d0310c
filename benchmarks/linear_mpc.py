"""Linear MPC speed: LinearMPC.step against the QP solvers called directly, in one run.

The problem of the seeds' "linear MPC, N = 20, 6 states, at 1 kHz": three double integrators
(positions and velocities) held over dt = 0.05 s, Q = diag(10, 10, 10, 1, 1, 1), R = 0.1 I,
|u| <= 1, |v| <= 0.5, P from the DARE, 200 closed-loop steps from a start that saturates the
inputs and the velocities. Timings: each identical closed loop is repeated, each step's time
is the minimum over the repeats, and the median over the steps is reported, with the machine's
load. The direct solvers get the QP data of every step precomputed (their floor); LinearMPC's
time includes forming that data from the measured state and the Python call.

    python -m nmpc.benchmarks.linear_mpc [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.linalg import expm

from nmpc.mpc.linear import LinearMPC

DT, N, STEPS = 0.05, 20, 200
X0 = np.array([3.0, -1.5, 0.9, 0.0, 0.2, 0.0])


def problem() -> LinearMPC:
    """The benchmark's controller."""
    Ac = np.zeros((6, 6))
    Ac[:3, 3:] = np.eye(3)
    Bc = np.vstack([np.zeros((3, 3)), np.eye(3)])
    E = expm(np.block([[Ac, Bc], [np.zeros((3, 9))]]) * DT)
    return LinearMPC(
        E[:6, :6],
        E[:6, 6:],
        np.diag([10.0, 10, 10, 1, 1, 1]),
        0.1 * np.eye(3),
        N,
        u_lb=-1.0,
        u_ub=1.0,
        x_lb=[-np.inf] * 3 + [-0.5] * 3,
        x_ub=[np.inf] * 3 + [0.5] * 3,
        dt=DT,
    )


def closed_loop(ctrl: LinearMPC) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States, controls and per-step times of one closed loop of LinearMPC."""
    ctrl.reset()
    x, xs, us, ts = X0.copy(), [], [], []
    for _ in range(STEPS):
        start = time.perf_counter()
        u = ctrl.step(x)
        ts.append(time.perf_counter() - start)
        xs.append(x)
        us.append(u)
        x = ctrl.A @ x + ctrl.B @ u
    return np.array(xs), np.array(us), np.array(ts)


def daqp_direct(data: list[tuple]) -> tuple[np.ndarray, np.ndarray]:
    """daqp.Model on precomputed QP data: update(f, bounds) + solve() per step."""
    import daqp

    H, f, A, bu, bl = data[0]
    m = daqp.Model()
    m.setup(H, f, A, bu, bl)
    m.settings = {"eps_prox": 0.0, "primal_tol": 1e-9}
    us, ts = [], []
    for _, f, _, bu, bl in data:
        start = time.perf_counter()
        m.update(f=f, bupper=bu, blower=bl)
        U = m.solve()[0]
        ts.append(time.perf_counter() - start)
        us.append(U[:3])
    return np.array(us), np.array(ts)


def osqp_direct(data: list[tuple]) -> tuple[np.ndarray, np.ndarray] | None:
    """OSQP (warm-started, tolerances 1e-9) on the same data; None if osqp is not installed."""
    try:
        import osqp
        import scipy.sparse as sp
    except ImportError:
        return None
    H, f, A, bu, bl = data[0]
    nU = H.shape[0]
    Afull = sp.csc_matrix(np.vstack([np.eye(nU), A]))
    s = osqp.OSQP()
    s.setup(
        sp.csc_matrix(np.triu(H)),
        f,
        Afull,
        bl,
        bu,
        verbose=False,
        eps_abs=1e-9,
        eps_rel=1e-9,
        polishing=False,
        max_iter=20000,
    )
    us, ts = [], []
    for _, f, _, bu, bl in data:
        start = time.perf_counter()
        s.update(q=f, l=bl, u=bu)
        res = s.solve(raise_error=False)
        ts.append(time.perf_counter() - start)
        us.append(res.x[:3])
    return np.array(us), np.array(ts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m nmpc.benchmarks.linear_mpc", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--repeat", type=int, default=5, help="identical closed loops")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        raise SystemExit("--repeat must be at least 1")
    ctrl = problem()
    load0 = os.getloadavg()
    runs = [closed_loop(ctrl) for _ in range(args.repeat)]
    X, U, _ = runs[0]
    t_lin = np.min([r[2] for r in runs], axis=0)
    data = [ctrl.qp(x) for x in X]
    direct = [daqp_direct(data) for _ in range(args.repeat)]
    t_daqp = np.min([d[1] for d in direct], axis=0)
    rows = [
        ("LinearMPC.step (daqp, warm active set)", t_lin, U),
        ("daqp.Model called directly", t_daqp, direct[0][0]),
    ]
    osqp_runs = [osqp_direct(data) for _ in range(args.repeat)]
    if osqp_runs[0] is not None:
        rows.append(
            (
                "OSQP called directly (warm, eps 1e-9)",
                np.min([o[1] for o in osqp_runs], axis=0),
                osqp_runs[0][0],
            )
        )
    saturated = int(np.sum(np.any(np.abs(U) > 1 - 1e-9, axis=1)))
    print(
        f"linear MPC: 6 states, 3 inputs, N = {N}, {STEPS} steps ({saturated} with a saturated "
        f"input), {args.repeat} repeats; load average {load0[0]:.2f} -> "
        f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    )
    print(
        f"{'solver':42s} {'median us':>10s} {'p95 us':>8s} {'solves/s':>10s} {'ratio':>6s} "
        f"{'max |u - u_lin|':>16s}"
    )
    base = float(np.median(t_daqp))
    for name, ts, us in rows:
        med = float(np.median(ts))
        print(
            f"{name:42s} {med * 1e6:10.1f} {np.percentile(ts, 95) * 1e6:8.1f} "
            f"{1 / med:10.0f} {med / base:6.2f} {np.max(np.abs(us - U)):16.1e}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
