"""The baseline column: benchmarks/PROBLEMS.md's P1 to P3 written by hand in plain CasADi and Ipopt.

This is what a user writes without any framework: SX symbols, an RK4 step, one ``nlpsol``
per problem, the decision vector stacked by hand. It shares no code with ``ocp``,
``transcription`` or ``mpc``, so a benchmark cell run through the framework and the same
problem run here measure the framework's overhead as a ratio in the same run.

* P1 cart-pole swing-up: single shooting, multiple shooting or Legendre collocation of
  degree 3, solved cold (``swingup_problem``, measured by ``open_loop``).
* P2 quadrotor hover and P3 car circle: a multiple-shooting MPC with x0 (and, for P3, the
  reference window) as NLP parameters, warm-started from the previous solution shifted by
  one interval, closed against an RK4 plant with 10 substeps (``closed_loop``); the same NLP
  solved once from x0 is the open-loop cell ('open_loop'). With solver='fatrop' the NLP
  is written stage by stage, as Fatrop takes it (its dimensions given), and the NLP
  functions are JIT-compiled by CasADi (jit=True, compiler 'shell').
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from nmpc.transcription.interrupt import check as check_interrupt

#: benchmarks/PROBLEMS.md's reference results (plain CasADi, Ipopt defaults).
REFERENCE = {
    "cartpole_swingup": {"objective": {"ss": 53.6638, "ms": 53.6638, "dc": 53.6628}},
    "quadrotor_hover": {"closed_loop_cost": 373.994},
    "car_circle": {"closed_loop_cost": 607.876},
}
BASELINE_PROBLEMS = tuple(REFERENCE)


# -- models, written out from benchmarks/PROBLEMS.md -----------------------------------------------
def cartpole_ode() -> ca.Function:
    """P1: x = [p, th, pd, thd], u = force; M = 1, m = 0.1, l = 0.5, g = 9.81."""
    M, m, l, g = 1.0, 0.1, 0.5, 9.81
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 1)
    th, pd, thd = x[1], x[2], x[3]
    s, c = ca.sin(th), ca.cos(th)
    D = M + m * s**2
    pdd = (u + m * l * thd**2 * s + m * g * s * c) / D
    thdd = -(u * c + m * l * thd**2 * s * c + (M + m) * g * s) / (l * D)
    return ca.Function("f", [x, u], [ca.vertcat(pd, thd, pdd, thdd)])


def quadrotor_ode() -> ca.Function:
    """P2: 12 states, 4 rotor thrusts, Crazyflie-like parameters, X configuration."""
    m, g, a, kappa = 0.027, 9.81, 0.046, 0.006
    d = a / np.sqrt(2.0)
    Jx, Jy, Jz = 1.4e-5, 1.4e-5, 2.17e-5
    x, u = ca.SX.sym("x", 12), ca.SX.sym("u", 4)
    phi, th, psi, p, q, r = x[6], x[7], x[8], x[9], x[10], x[11]
    f1, f2, f3, f4 = u[0], u[1], u[2], u[3]
    F = f1 + f2 + f3 + f4
    cphi, sphi, cth, sth = ca.cos(phi), ca.sin(phi), ca.cos(th), ca.sin(th)
    cpsi, spsi = ca.cos(psi), ca.sin(psi)
    vdot = ca.vertcat(
        F / m * (cphi * sth * cpsi + sphi * spsi),
        F / m * (cphi * sth * spsi - sphi * cpsi),
        F / m * cphi * cth - g,
    )
    euler = ca.vertcat(
        p + (q * sphi + r * cphi) * ca.tan(th), q * cphi - r * sphi, (q * sphi + r * cphi) / cth
    )
    tx, ty = d * (-f1 - f2 + f3 + f4), d * (-f1 + f2 + f3 - f4)
    tz = kappa * (-f1 + f2 - f3 + f4)
    wdot = ca.vertcat(
        (tx - (Jz - Jy) * q * r) / Jx, (ty - (Jx - Jz) * p * r) / Jy, (tz - (Jy - Jx) * p * q) / Jz
    )
    return ca.Function("f", [x, u], [ca.vertcat(x[3:6], vdot, euler, wdot)])


def bicycle_ode(L: float = 0.33) -> ca.Function:
    """P3: x = [px, py, psi, v], u = [a, delta]."""
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    psi, v = x[2], x[3]
    return ca.Function(
        "f", [x, u], [ca.vertcat(v * ca.cos(psi), v * ca.sin(psi), v * ca.tan(u[1]) / L, u[0])]
    )


def rk4(f: ca.Function, x, u, h: float, M: int = 1):
    """Classic RK4 with M substeps of h / M, u held."""
    hs = h / M
    for _ in range(M):
        k1 = f(x, u)
        k2 = f(x + hs / 2 * k1, u)
        k3 = f(x + hs / 2 * k2, u)
        k4 = f(x + hs * k3, u)
        x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _simulator(f: ca.Function, h: float, M: int) -> ca.Function:
    x, u = ca.SX.sym("x", f.size1_in(0)), ca.SX.sym("u", f.size1_in(1))
    return ca.Function("F", [x, u], [rk4(f, x, u, h, M)])


_NLPSOL_OPTIONS = {
    "expand",
    "jit",
    "jit_options",
    "compiler",
    "error_on_fail",
    "print_time",
    "calc_lam_p",
    "calc_lam_x",
    "bound_consistency",
    "verbose",
    "record_time",
}


def _options(options: dict | None) -> dict:
    """nlpsol options: print off, times recorded; nlpsol's own keys go to nlpsol, the rest
    ('ipopt.tol' or 'tol') to Ipopt."""
    opts: dict = {
        "print_time": False,
        "record_time": True,
        "ipopt": {"print_level": 0, "sb": "yes"},
    }
    for key, value in (options or {}).items():
        if key in _NLPSOL_OPTIONS:
            opts[key] = value
        else:
            opts["ipopt"][key.removeprefix("ipopt.")] = value
    return opts


def _stats(solver) -> dict:
    st = solver.stats()
    fn = sum(v for k, v in st.items() if k.startswith("t_wall_nlp_"))
    return {
        "success": bool(st["success"]),
        "status": str(st["return_status"]),
        "unified_status": str(st.get("unified_return_status")),
        "iterations": int(st["iter_count"]),
        "t_wall_total": float(st["t_wall_total"]),
        "t_wall_fn_eval": float(fn),
    }


def _violation(g: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> float:
    return float(np.max(np.concatenate([[0.0], lbg - g, g - ubg])))


def nlp_size(nlp: dict) -> dict:
    """Variables, constraints and nonzeros of the constraint Jacobian and of the (full,
    symmetric) Hessian of the Lagrangian f + lam' g."""
    w, g, f = nlp["x"], nlp["g"], nlp["f"]
    lam = type(g).sym("lam", g.shape[0])  # MX for the single-shooting family
    return {
        "variables": int(w.shape[0]),
        "constraints": int(g.shape[0]),
        "nnz_jacobian": int(ca.jacobian(g, w).nnz()),
        "nnz_hessian": int(ca.hessian(f + ca.dot(lam, g), w)[0].nnz()),
    }


@dataclass
class Problem:
    """A hand-built NLP: the nlpsol problem, bounds, guess, and how to read u back."""

    nlp: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    w0: np.ndarray
    controls: Callable[[np.ndarray], np.ndarray]
    final_state: Callable[[np.ndarray], np.ndarray]
    p: np.ndarray | None = None


# -- P1 ----------------------------------------------------------------------------------
def swingup_problem(transcription: str = "ms", N: int = 50, T: float = 2.0) -> Problem:
    """P1 as benchmarks/PROBLEMS.md states it: ``transcription`` 'ss', 'ms' or 'dc' (Legendre 3)."""
    f = cartpole_ode()
    h = T / N
    x0, xf = np.zeros(4), np.array([0.0, np.pi, 0.0, 0.0])
    line = lambda t: x0 + (xf - x0) * t / T  # noqa: E731 - the cold guess
    if transcription == "ss":
        U = ca.SX.sym("U", N)
        x = ca.DM(x0)
        for k in range(N):
            x = rk4(f, x, U[k], h)
        nlp = {"x": U, "f": h * ca.sumsqr(U), "g": x}
        xN = ca.Function("xN", [U], [x])
        return Problem(
            nlp,
            np.full(N, -20.0),
            np.full(N, 20.0),
            xf,
            xf,
            np.zeros(N),
            lambda w: w,
            lambda w: np.array(xN(w)).ravel(),
        )
    if transcription == "ms":
        X, U = ca.SX.sym("X", 4, N + 1), ca.SX.sym("U", 1, N)
        g = [X[:, 0] - x0]
        for k in range(N):
            g.append(X[:, k + 1] - rk4(f, X[:, k], U[:, k], h))
        g.append(X[:, N] - xf)
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        lbx = np.r_[np.full(4 * (N + 1), -np.inf), np.full(N, -20.0)]
        ubx = -lbx
        guess = np.r_[np.concatenate([line(k * h) for k in range(N + 1)]), np.zeros(N)]
        ng = 4 * (N + 2)
        return Problem(
            {"x": w, "f": h * ca.sumsqr(U), "g": ca.vertcat(*g)},
            lbx,
            ubx,
            np.zeros(ng),
            np.zeros(ng),
            guess,
            lambda w: w[4 * (N + 1) :],
            lambda w: w[4 * N : 4 * (N + 1)],
        )
    if transcription == "dc":
        d = 3
        tau = np.append(0.0, ca.collocation_points(d, "legendre"))
        C, D = np.zeros((d + 1, d + 1)), np.zeros(d + 1)
        for r in range(d + 1):
            p = np.poly1d([1.0])
            for j in range(d + 1):
                if j != r:
                    p *= np.poly1d([1.0, -tau[j]]) / (tau[r] - tau[j])
            D[r], C[r] = p(1.0), np.polyder(p)(tau)
        w, lbx, ubx, guess, g = [], [], [], [], []
        Xk = ca.SX.sym("X0", 4)
        w.append(Xk)
        lbx += [-np.inf] * 4
        guess += list(line(0.0))
        g.append(Xk - x0)
        J = 0
        for k in range(N):
            Uk = ca.SX.sym(f"U{k}")
            w.append(Uk)
            lbx += [-20.0]
            guess += [0.0]
            J += h * Uk**2
            Xc = [ca.SX.sym(f"X{k}_{j}", 4) for j in range(1, d + 1)]
            for j in range(d):
                w.append(Xc[j])
                lbx += [-np.inf] * 4
                guess += list(line((k + tau[j + 1]) * h))
            pts = [Xk] + Xc
            for j in range(1, d + 1):
                xp = sum(C[r, j] * pts[r] for r in range(d + 1))
                g.append(h * f(pts[j], Uk) - xp)
            x_end = sum(D[r] * pts[r] for r in range(d + 1))
            Xk = ca.SX.sym(f"X{k + 1}", 4)
            w.append(Xk)
            lbx += [-np.inf] * 4
            guess += list(line((k + 1) * h))
            g.append(Xk - x_end)
        g.append(Xk - xf)
        wv, gv = ca.vertcat(*w), ca.vertcat(*g)
        lb = np.array(lbx)
        ub = np.where(np.isfinite(lb), 20.0, np.inf)
        per = 1 + 4 * (d + 1)
        iu = [4 + k * per for k in range(N)]
        ng = gv.shape[0]
        return Problem(
            {"x": wv, "f": J, "g": gv},
            lb,
            ub,
            np.zeros(ng),
            np.zeros(ng),
            np.array(guess),
            lambda w: w[iu],
            lambda w: w[-4:],
        )
    raise ValueError(f"transcription must be 'ss', 'ms' or 'dc', got {transcription!r}")


# -- P2 and P3 ---------------------------------------------------------------------------
@dataclass
class Tracking:
    """An MPC problem of benchmarks/PROBLEMS.md: model, weights, bounds, reference, start."""

    f: ca.Function
    Q: np.ndarray
    R: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    xref: Callable[[np.ndarray], np.ndarray]  # times (n,) -> (n, nx)
    uref: np.ndarray
    x0: np.ndarray
    steps: int


def tracking_problem(name: str) -> Tracking:
    """P2 ('quadrotor_hover') or P3 ('car_circle')."""
    if name == "quadrotor_hover":
        uref = np.full(4, 0.027 * 9.81 / 4)
        xr = np.r_[1.0, 1.0, 1.0, np.zeros(9)]
        return Tracking(
            quadrotor_ode(),
            np.diag([10.0] * 3 + [1.0] * 6 + [0.1] * 3),
            1000.0 * np.eye(4),
            np.zeros(4),
            np.full(4, 0.15),
            lambda t: np.tile(xr, (len(np.atleast_1d(t)), 1)),
            uref,
            np.zeros(12),
            100,
        )
    if name == "car_circle":
        R, V, L = 2.0, 1.5, 0.33
        w = V / R

        def circle(t):
            t = np.atleast_1d(np.asarray(t, float))
            return np.stack(
                [R * np.cos(w * t), R * np.sin(w * t), w * t + np.pi / 2, np.full_like(t, V)],
                axis=1,
            )

        return Tracking(
            bicycle_ode(L),
            np.diag([10.0, 10.0, 1.0, 1.0]),
            np.diag([0.1, 1.0]),
            np.array([-3.0, -0.5]),
            np.array([3.0, 0.5]),
            circle,
            np.array([0.0, np.arctan(L / R)]),
            np.zeros(4),
            200,
        )
    raise ValueError(f"no baseline for {name!r}; baselines: {list(BASELINE_PROBLEMS)}")


def tracking_nlp(prob: Tracking, N: int, dt: float) -> tuple[dict, np.ndarray, np.ndarray]:
    """The multiple-shooting MPC NLP with parameters P = [x0, xr_0, ..., xr_N] (nx x N+2):
    sum_k l(x_k, u_k, xr_k) + (x_N - xr_N)' Q (x_N - xr_N), x_0 = x0, RK4 gaps; and lbx, ubx."""
    nx, nu = prob.Q.shape[0], prob.R.shape[0]
    X, U = ca.SX.sym("X", nx, N + 1), ca.SX.sym("U", nu, N)
    P = ca.SX.sym("P", nx, N + 2)
    Q, R, ur = ca.DM(prob.Q), ca.DM(prob.R), ca.DM(prob.uref)
    J, g = 0, [X[:, 0] - P[:, 0]]
    for k in range(N):
        e, du = X[:, k] - P[:, k + 1], U[:, k] - ur
        J += ca.bilin(Q, e, e) + ca.bilin(R, du, du)
        g.append(X[:, k + 1] - rk4(prob.f, X[:, k], U[:, k], dt))
    e = X[:, N] - P[:, N + 1]
    J += ca.bilin(Q, e, e)
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": J, "g": ca.vertcat(*g), "p": ca.vec(P)}
    lbx = np.r_[np.full(nx * (N + 1), -np.inf), np.tile(prob.u_lb, N)]
    ubx = np.r_[np.full(nx * (N + 1), np.inf), np.tile(prob.u_ub, N)]
    return nlp, lbx, ubx


def tracking_nlp_stages(prob: Tracking, N: int, dt: float) -> tuple[dict, dict, np.ndarray]:
    """The same MPC NLP stage by stage for Fatrop: w = [x_0, u_0, x_1, ..., x_N], stage k's
    constraints x_{k+1} - F(x_k, u_k) (then x_0 - x0 in stage 0); its nlpsol arguments
    (bounds) and the Fatrop dimensions, and the indices of w in the order of tracking_nlp's."""
    nx, nu = prob.Q.shape[0], prob.R.shape[0]
    X, U = ca.SX.sym("X", nx, N + 1), ca.SX.sym("U", nu, N)
    P = ca.SX.sym("P", nx, N + 2)
    Q, R, ur = ca.DM(prob.Q), ca.DM(prob.R), ca.DM(prob.uref)
    J, g, w = 0, [], []
    for k in range(N):
        e, du = X[:, k] - P[:, k + 1], U[:, k] - ur
        J += ca.bilin(Q, e, e) + ca.bilin(R, du, du)
        w += [X[:, k], U[:, k]]
        g.append(X[:, k + 1] - rk4(prob.f, X[:, k], U[:, k], dt))
        if k == 0:
            g.append(X[:, 0] - P[:, 0])
    e = X[:, N] - P[:, N + 1]
    J += ca.bilin(Q, e, e)
    w.append(X[:, N])
    nlp = {"x": ca.vertcat(*w), "f": J, "g": ca.vertcat(*g), "p": ca.vec(P)}
    stage = np.r_[np.full(nx, -np.inf), prob.u_lb], np.r_[np.full(nx, np.inf), prob.u_ub]
    args = {
        "lbx": np.r_[np.tile(stage[0], N), np.full(nx, -np.inf)],
        "ubx": np.r_[np.tile(stage[1], N), np.full(nx, np.inf)],
        "lbg": 0,
        "ubg": 0,
    }
    dims = {"N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0], "ng": [nx] + [0] * N}
    per = nx + nu
    order = np.r_[
        [k * per + i for k in range(N + 1) for i in range(nx)],
        [k * per + nx + i for k in range(N) for i in range(nu)],
    ]
    return nlp, {**args, "dims": dims}, order


def tracking_parameters(prob: Tracking, N: int, dt: float, x: np.ndarray, t: float):
    """[x0; xr(t), xr(t + dt), ..., xr(t + N dt)]."""
    return np.concatenate([x, prob.xref(t + dt * np.arange(N + 1)).ravel()])


def tracking_guess(prob: Tracking, N: int, x: np.ndarray) -> np.ndarray:
    """All states x, all inputs uref (benchmarks/PROBLEMS.md's step-0 guess)."""
    return np.r_[np.tile(x, N + 1), np.tile(prob.uref, N)]


def tracking_problem_at_start(name: str, N: int, dt: float) -> Problem:
    """The P2/P3 MPC NLP at t = 0 from x0, cold, as one open-loop problem."""
    prob = tracking_problem(name)
    nx, nu = prob.Q.shape[0], prob.R.shape[0]
    nlp, lbx, ubx = tracking_nlp(prob, N, dt)
    ng = nx * (N + 1)
    return Problem(
        nlp,
        lbx,
        ubx,
        np.zeros(ng),
        np.zeros(ng),
        tracking_guess(prob, N, prob.x0),
        lambda w: w[nx * (N + 1) :].reshape(N, nu),
        lambda w: w[nx * N : nx * (N + 1)],
        tracking_parameters(prob, N, dt, prob.x0, 0.0),
    )


def open_loop(
    name: str,
    N: int | None = None,
    transcription: str = "ms",
    repeat: int = 5,
    options: dict | None = None,
) -> dict:
    """Build and solve one baseline OCP as benchmarks/PROBLEMS.md measures it: build time (problem
    and solver), the first solve (the warm-up), then ``repeat`` timed solves from the same
    cold guess. P1 takes any ``transcription``; P2 and P3 (whose horizon is 1 s) only 'ms'.
    ``final_error`` is max |x_sim(T) - x_N| with u re-simulated by RK4, 100 substeps."""
    start = time.perf_counter()
    if name == "cartpole_swingup":
        N = N or 50
        pb, T, x0, f = swingup_problem(transcription, N), 2.0, np.zeros(4), cartpole_ode()
    else:
        if transcription != "ms":
            raise ValueError(f"the {name} baseline is multiple shooting only")
        N, T = N or 20, 1.0
        pb = tracking_problem_at_start(name, N, T / N)
        tracking = tracking_problem(name)
        x0, f = tracking.x0, tracking.f
    solver = ca.nlpsol("baseline", "ipopt", pb.nlp, _options(options))
    build = time.perf_counter() - start
    args = dict(x0=pb.w0, lbx=pb.lbx, ubx=pb.ubx, lbg=pb.lbg, ubg=pb.ubg)
    if pb.p is not None:
        args["p"] = pb.p
    times, records = [], []
    for _ in range(repeat + 1):
        t0 = time.perf_counter()
        out = solver(**args)
        times.append(time.perf_counter() - t0)
        check_interrupt()  # the harness: Ctrl-C stops the cell, Ipopt would hide it
        records.append(_stats(solver))
    w = np.array(out["x"]).ravel()
    u = np.atleast_2d(pb.controls(w).reshape(N, -1))
    F = _simulator(f, T / N, 100)
    x = x0.copy()
    for k in range(N):
        x = np.array(F(x, u[k])).ravel()
    last = records[-1]
    return {
        "objective": float(out["f"]),
        "success": last["success"],
        "status": last["status"],
        "iterations": last["iterations"],
        "constraint_violation": _violation(np.array(out["g"]).ravel(), pb.lbg, pb.ubg),
        "final_error": float(np.max(np.abs(x - pb.final_state(w)))),
        "u": u,
        "size": nlp_size(pb.nlp),
        "build_time": build,
        "first_solve_time": times[0],
        "solve_times": times[1:],
        "t_wall_total": [r["t_wall_total"] for r in records[1:]],
        "t_wall_fn_eval": [r["t_wall_fn_eval"] for r in records[1:]],
    }


class BaselineMPC:
    """The P2/P3 MPC by hand: one nlpsol, warm-started from the shifted previous solution;
    Ipopt on tracking_nlp, or (solver='fatrop') Fatrop with JIT-compiled functions on
    tracking_nlp_stages."""

    def __init__(
        self,
        prob: Tracking,
        N: int = 20,
        dt: float = 0.05,
        options: dict | None = None,
        solver: str = "ipopt",
    ) -> None:
        start = time.perf_counter()
        self.prob, self.N, self.dt = prob, N, dt
        self.nx, self.nu = prob.Q.shape[0], prob.R.shape[0]
        if solver == "ipopt":
            self.nlp, self.lbx, self.ubx = tracking_nlp(prob, N, dt)
            self.solver = ca.nlpsol("baseline", "ipopt", self.nlp, _options(options))
            self.order = None
        elif solver == "fatrop":
            self.nlp, args, order = tracking_nlp_stages(prob, N, dt)
            self.lbx, self.ubx = args["lbx"], args["ubx"]
            self.order = order  # tracking_nlp's layout read from this one
            opts = {
                "print_time": False,
                "record_time": True,
                "structure_detection": "manual",
                **args["dims"],
                "jit": True,
                "compiler": "shell",
                "jit_options": {"flags": ["-O1"], "verbose": False},
                "fatrop": {"print_level": 0, **(options or {})},
            }
            self.solver = ca.nlpsol("baseline", "fatrop", self.nlp, opts)
        else:
            raise ValueError(f"the baseline solver is 'ipopt' or 'fatrop', got {solver!r}")
        self.w: np.ndarray | None = None
        self.build_time = time.perf_counter() - start

    def shifted(self) -> np.ndarray:
        """The previous solution shifted by one interval, last entry repeated (in the
        ordering of tracking_nlp: all states, then all controls)."""
        nx, nu, N = self.nx, self.nu, self.N
        X = self.w[: nx * (N + 1)].reshape(N + 1, nx)
        U = self.w[nx * (N + 1) :].reshape(N, nu)
        return np.r_[np.vstack([X[1:], X[-1:]]).ravel(), np.vstack([U[1:], U[-1:]]).ravel()]

    def step(self, x: np.ndarray, t: float) -> tuple[np.ndarray, dict]:
        """Solve from x at t; return the clipped first control and the solver record."""
        w0 = tracking_guess(self.prob, self.N, x) if self.w is None else self.shifted()
        p = tracking_parameters(self.prob, self.N, self.dt, x, t)
        if self.order is not None:
            w0 = w0[np.argsort(self.order)]
        start = time.perf_counter()
        out = self.solver(x0=w0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=0, ubg=0)
        info = {"solve_time": time.perf_counter() - start} | _stats(self.solver)
        check_interrupt()  # the harness: Ctrl-C stops the run, Ipopt would hide it
        w = np.array(out["x"]).ravel()
        if self.order is not None:
            w = w[self.order]
        if info["success"]:
            self.w = w
        i = self.nx * (self.N + 1)
        return np.clip(w[i : i + self.nu], self.prob.u_lb, self.prob.u_ub), info


def closed_loop(
    name: str,
    N: int = 20,
    dt: float = 0.05,
    steps: int | None = None,
    options: dict | None = None,
    solver: str = "ipopt",
    mpc: BaselineMPC | None = None,
) -> dict:
    """P2 or P3 closed against the RK4 plant (10 substeps per step): trajectory, per-step
    records and J_cl = sum_i l(x_i, u_i, xr(t_i)); 'solver' 'ipopt' or 'fatrop' (+ JIT);
    'mpc' a controller built before (run again from a cold start)."""
    prob = tracking_problem(name)
    steps = prob.steps if steps is None else steps
    mpc = BaselineMPC(prob, N, dt, options, solver) if mpc is None else mpc
    mpc.w = None
    plant = _simulator(prob.f, dt, 10)
    x, xs, us, infos, step_times = prob.x0.copy(), [prob.x0.copy()], [], [], []
    for i in range(steps):
        start = time.perf_counter()
        u, info = mpc.step(x, i * dt)
        step_times.append(time.perf_counter() - start)
        infos.append(info)
        us.append(u)
        x = np.array(plant(x, u)).ravel()
        xs.append(x)
    X, U = np.array(xs), np.array(us)
    t = dt * np.arange(steps + 1)
    E, dU = X[:-1] - prob.xref(t[:-1]), U - prob.uref
    J_cl = float(np.einsum("ij,jk,ik->", E, prob.Q, E) + np.einsum("ij,jk,ik->", dU, prob.R, dU))
    return {
        "t": t,
        "x": X,
        "u": U,
        "ref": prob.xref(t),
        "closed_loop_cost": J_cl,
        "steps": infos,
        "step_time": np.array(step_times),
        "build_time": mpc.build_time,
        "size": nlp_size(mpc.nlp),
        "u_lb": prob.u_lb,
        "u_ub": prob.u_ub,
    }
