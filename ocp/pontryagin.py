"""Pontryagin's minimum principle: an indirect solver and a check of direct solutions.

With the Hamiltonian ``H(x, u, lam, p, t) = L(x, u, p, t) + lam' f(x, u, p, t)`` an optimal
control satisfies the necessary conditions

    x'   =  dH/dlam = f,                      x(t0) = x0,
    lam' = -dH/dx,                            lam(T) = dE/dx + (de/dx)' nu,   e(x(T)) = 0,
    u(t) = argmin_{u_lb <= u <= u_ub} H(x(t), u, lam(t), p, t),
    H(T) + dE/dT + nu' de/dT = 0              (free final time only),

and for an autonomous problem H is constant along the optimum (equal to -dE/dT when T is
free, so H + 1 = 0 for the DSL's minimum time with E = T, which is the classical H = 0 of
the form with L = 1).

``solve_indirect`` solves this two-point boundary value problem by multiple shooting on
the initial co-state; ``check_pontryagin`` tests a direct-method solution against it, with
the co-state estimated from the multipliers of the continuity constraints.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .problem import OCP, CompiledOCP, FreeTime


@dataclass(frozen=True)
class Hamiltonian:
    """The symbolic pieces of the minimum principle for one compiled OCP.

    ``H(x, u, lam, p, t, r)``, the co-state right-hand side ``lam_dot = -dH/dx`` and the
    switching function ``sigma = dH/du`` with the same inputs, and the pointwise minimiser
    ``u_star(x, lam, p, t, r)``. ``kind`` says how u* is formed:

    * ``'quadratic'``: H quadratic in u, u* = clip(-H_uu^-1 H_u(u=0)) (one exact Newton step);
    * ``'newton'``: H smooth and (assumed) strictly convex in u, ``newton_steps`` symbolic
      Newton steps on H_u = 0 from the control guess, then clipped;
    * ``'bang_bang'``: H affine in u, u*_i = u_lb_i where sigma_i > 0, u_ub_i where < 0;
    * ``'unsupported'``: no closed-form minimiser; ``u_star`` is None and ``reason`` says why.

    Clipping to the box is the exact constrained minimiser only for separable H (diagonal
    H_uu), which is required when there is more than one bounded control.
    """

    kind: str
    H: ca.Function
    lam_dot: ca.Function
    sigma: ca.Function
    u_star: ca.Function | None
    autonomous: bool
    reason: str = ""


def _minimiser(pr: CompiledOCP, u: ca.SX, Hu: ca.SX, newton_steps: int) -> tuple[str, ca.SX | str]:
    """The kind of the pointwise minimiser and its expression (or why there is none)."""
    Huu = ca.jacobian(Hu, u)
    affine = [not ca.depends_on(Hu[i], u) for i in range(pr.nu)]
    lb, ub = ca.DM(pr.u_lb), ca.DM(pr.u_ub)
    if all(affine):
        unbounded = np.flatnonzero(~(np.isfinite(pr.u_lb) & np.isfinite(pr.u_ub)))
        if unbounded.size:
            return "unsupported", (
                "H is affine in u, so the minimiser is bang-bang and needs finite bounds on "
                f"every control; control {pr.control_names[unbounded[0]]} is unbounded"
            )
        return "bang_bang", ca.if_else(Hu > 0, lb, ub)
    if any(affine):
        return "unsupported", (
            "H is affine in some controls and not in others: mixed "
            "bang-bang and smooth controls are not supported"
        )
    bounded = np.isfinite(pr.u_lb) | np.isfinite(pr.u_ub)
    if bounded.any() and any(
        not Huu[i, j].is_zero() for i in range(pr.nu) for j in range(pr.nu) if i != j
    ):
        return "unsupported", (
            "bounded controls with a non-separable H (H_uu not diagonal): "
            "clipping the unconstrained minimiser would not minimise H"
        )
    if not ca.depends_on(Huu, u):
        zero = ca.DM.zeros(pr.nu)
        v = -ca.solve(ca.substitute(Huu, u, zero), ca.substitute(Hu, u, zero))
        kind = "quadratic"
    else:
        v = ca.DM(pr.u_guess)
        for _ in range(newton_steps):
            v = v - ca.solve(ca.substitute(Huu, u, v), ca.substitute(Hu, u, v))
        kind = "newton"
    return kind, ca.fmin(ca.fmax(v, lb), ub)


def hamiltonian(prob: OCP | CompiledOCP, newton_steps: int = 8) -> Hamiltonian:
    """Form H = L + lam' f, -dH/dx, dH/du and the pointwise minimiser u*(x, lam)."""
    pr = prob.compile() if isinstance(prob, OCP) else prob
    if pr.nu == 0:
        raise ValueError(f"OCP {pr.name!r} has no controls: there is no Hamiltonian to minimise")
    x, u, lam = ca.SX.sym("x", pr.nx), ca.SX.sym("u", pr.nu), ca.SX.sym("lam", pr.nx)
    p, t, r = ca.SX.sym("p", pr.np_), ca.SX.sym("t"), ca.SX.sym("r", pr.nr)
    H = pr.L(x, u, p, t, r) + ca.dot(lam, pr.f(x, u, p, t, r))
    Hu = ca.gradient(H, u)
    kind, u_opt = _minimiser(pr, u, Hu, newton_steps)
    full, names = [x, u, lam, p, t, r], ["x", "u", "lam", "p", "t", "r"]
    return Hamiltonian(
        kind=kind,
        H=ca.Function("H", full, [H], names, ["H"]),
        lam_dot=ca.Function("lam_dot", full, [-ca.gradient(H, x)], names, ["lam_dot"]),
        sigma=ca.Function("sigma", full, [Hu], names, ["sigma"]),
        u_star=None
        if kind == "unsupported"
        else ca.Function("u_star", [x, lam, p, t, r], [u_opt], ["x", "lam", "p", "t", "r"], ["u"]),
        autonomous=pr.nr == 0 and not ca.depends_on(H, t),
        reason=u_opt if kind == "unsupported" else "",
    )


# ---------------------------------------------------------------------------------------
# The indirect method
# ---------------------------------------------------------------------------------------


@dataclass
class IndirectSolution:
    """The solution of the boundary value problem of the minimum principle.

    Arrays are (time, dimension) on the fine RK4 grid: ``x``, ``u`` = u*(x, lam), the
    co-state ``lam``, ``H`` and the switching function ``sigma`` = dH/du. ``switch_times`` are
    the bang-bang switches (empty for a smooth control), ``nu`` the endpoint multipliers,
    ``residual`` the largest residual of the shooting equations and ``method`` describes the
    formulation used.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    H: np.ndarray
    objective: float
    T: float
    success: bool
    status: str
    method: str
    residual: float
    nu: np.ndarray
    switch_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sigma: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def plot(self, path: str | None = None, title: str | None = None):
        """States, co-states and the control with the switching function sigma = dH/du (its
        sign changes are the switches of a bang-bang control); saved to ``path`` if given."""
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True, layout="constrained")
        for ax, data, name in ((axes[0], self.x, "x"), (axes[1], self.lam, "lambda")):
            for i in range(data.shape[1]):
                ax.plot(self.t, data[:, i], label=f"{name}[{i}]")
            ax.set_ylabel("state" if name == "x" else "co-state")
            ax.legend(fontsize=7, ncols=min(4, data.shape[1]))
        ax = axes[2]
        for i in range(self.u.shape[1]):
            ax.plot(self.t, self.u[:, i], label=f"u[{i}]")
        if self.sigma.size:
            for i in range(self.sigma.shape[1]):
                ax.plot(self.t, self.sigma[:, i], "--", label=f"sigma[{i}] = dH/du[{i}]")
        for s in self.switch_times:
            ax.axvline(s, color="k", lw=0.6, alpha=0.5)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel("control, switching")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7)
        fig.suptitle(
            title or f"Pontryagin: J = {self.objective:.6g}, T = {self.T:.6g} s", fontsize=9
        )
        if path is not None:
            fig.savefig(path, dpi=110)
            plt.close(fig)
        return fig


def _indirect_checks(pr: CompiledOCP) -> None:
    """Raise a ValueError naming what the indirect method cannot handle."""
    if pr.x0 is None and not pr.x0_parametric:
        raise ValueError(
            f"OCP {pr.name!r} has a free initial state: the indirect method needs x(t0) fixed "
            "(call ocp.initial_state(x0), or ocp.initial_state() and pass x0=...)"
        )
    if pr.h.numel_out(0):
        raise ValueError(
            f"OCP {pr.name!r} has path constraints: the indirect method supports only control "
            "bounds (path constraints need multipliers in the Hamiltonian)"
        )
    if np.isfinite(pr.x_lb).any() or np.isfinite(pr.x_ub).any():
        raise ValueError(
            f"OCP {pr.name!r} has state bounds: state constraints (co-state jumps) are not "
            "supported by the indirect method"
        )
    if pr.nr:
        raise ValueError(
            f"OCP {pr.name!r} uses reference signals: the indirect method needs the problem "
            "as expressions of ocp.t"
        )
    if np.any(pr.e_lb != pr.e_ub):
        raise ValueError(
            f"OCP {pr.name!r} has inequality endpoint conditions: only e(x(T), p, T) = c "
            "is supported"
        )


class _Flow:
    """RK4 flow of z = [x; lam] under a control law u(x, lam, p, t, c).

    ``phi(z0, t0, dt, p, c)`` integrates z' = [f; -dH/dx] and q' = L with ``steps`` RK4
    steps over [t0, t0 + dt]; it returns z(t0 + dt), the cost integral and all step states.
    ``H_end(z, p, t, c)`` is the (possibly smoothed) Hamiltonian under the same law.
    """

    def __init__(
        self,
        pr: CompiledOCP,
        ham: Hamiltonian,
        law: Callable[..., ca.SX],
        nc: int,
        steps: int,
        extra_H: Callable[..., ca.SX] | None = None,
    ) -> None:
        nx = pr.nx
        z, p, t, c = (
            ca.SX.sym("z", 2 * nx),
            ca.SX.sym("p", pr.np_),
            ca.SX.sym("t"),
            ca.SX.sym("c", nc),
        )
        x, lam, r = z[:nx], z[nx:], ca.DM.zeros(0, 1)
        u = law(x, lam, p, t, c)
        dz = ca.vertcat(pr.f(x, u, p, t, r), ham.lam_dot(x, u, lam, p, t, r))
        F = ca.Function("F", [z, t, p, c], [dz, pr.L(x, u, p, t, r)])
        Hz = ham.H(x, u, lam, p, t, r) + (0 if extra_H is None else extra_H(x, lam, p, t, c))
        self.H_end = ca.Function("H_end", [z, p, t, c], [Hz])
        self.u = ca.Function("u", [z, p, t, c], [u])
        self.sigma = ca.Function("sigma", [z, p, t, c], [ham.sigma(x, u, lam, p, t, r)])
        z0, t0, dt = ca.SX.sym("z0", 2 * nx), ca.SX.sym("t0"), ca.SX.sym("dt")
        h = dt / steps
        zk, q, Z = z0, ca.SX(0), [z0]
        for i in range(steps):
            tk = t0 + i * h
            k1, l1 = F(zk, tk, p, c)
            k2, l2 = F(zk + h / 2 * k1, tk + h / 2, p, c)
            k3, l3 = F(zk + h / 2 * k2, tk + h / 2, p, c)
            k4, l4 = F(zk + h * k3, tk + h, p, c)
            zk = zk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q = q + h / 6 * (l1 + 2 * l2 + 2 * l3 + l4)
            Z.append(zk)
        self.steps = steps
        self.phi = ca.Function("phi", [z0, t0, dt, p, c], [zk, q, ca.horzcat(*Z)])


class _Boundary:
    """Endpoint conditions at T: e(x) = c, lam - dE/dx - (de/dx)' nu = 0, and the free-time
    condition H + dE/dT + nu' de/dT = 0 as ``transversality(x, lam, nu, p, T)`` and
    ``time_condition(x, nu, p, T)`` (to which H(T) is added)."""

    def __init__(self, pr: CompiledOCP) -> None:
        x, p, T = ca.SX.sym("x", pr.nx), ca.SX.sym("p", pr.np_), ca.SX.sym("T")
        lam, nu = ca.SX.sym("lam", pr.nx), ca.SX.sym("nu", pr.e_lb.size)
        E = pr.E(x, p, T, ca.DM.zeros(0, 1))
        e = pr.e(x, p, T)
        trans = lam - ca.gradient(E, x) - ca.jacobian(e, x).T @ nu
        dT = ca.gradient(E, T) + ca.dot(nu, ca.jacobian(e, T))
        self.ne = pr.e_lb.size
        self.e = ca.Function("e", [x, p, T], [e - ca.DM(pr.e_lb)])
        self.transversality = ca.Function("trans", [x, lam, nu, p, T], [trans])
        self.time_condition = ca.Function("dT", [x, nu, p, T], [dT])
        self.E = ca.Function("E", [x, p, T], [E])


def _root_solver(
    V: ca.MX, G: ca.MX, v0: np.ndarray, lbv, ubv, lbg, ubg, tol: float, P: ca.MX | None = None
) -> tuple[ca.Function, dict]:
    """Ipopt on G(V) = 0 (square, bounds on V) with a zero objective, and its arguments."""
    prob = {"x": V, "f": ca.MX(0), "g": G}
    if P is not None:
        prob["p"] = P
    opts = {
        "print_time": False,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "tol": tol,
            "constr_viol_tol": tol,
            "max_iter": 500,
        },
    }
    return ca.nlpsol("pmp", "ipopt", prob, opts), dict(x0=v0, lbx=lbv, ubx=ubv, lbg=lbg, ubg=ubg)


def _smoothed_law(pr: CompiledOCP, ham: Hamiltonian):
    """The bang-bang minimiser smoothed by a log barrier, with eps = c as its parameter.

    With u = m + w v, m = (lb + ub)/2, w = (ub - lb)/2, H + eps sum -log(1 - v_i^2) is
    minimised over v in (-1, 1) by v_i = -s_i / (eps + q_i), s_i = w_i sigma_i,
    q_i = sqrt(eps^2 + s_i^2); v -> -sign(sigma) as eps -> 0. The barrier there is
    eps sum log((eps + q_i) / (2 eps)), since 1 - v_i^2 = 2 eps / (eps + q_i).
    """
    m, w = ca.DM((pr.u_lb + pr.u_ub) / 2), ca.DM((pr.u_ub - pr.u_lb) / 2)
    zero = ca.DM.zeros(pr.nu)

    def s_q(x, lam, p, t, c):
        s = w * ham.sigma(x, zero, lam, p, t, ca.DM.zeros(0, 1))
        return s, ca.sqrt(c**2 + s**2)

    def law(x, lam, p, t, c):
        s, q = s_q(x, lam, p, t, c)
        return m - w * s / (c + q)

    def barrier(x, lam, p, t, c):
        _, q = s_q(x, lam, p, t, c)
        return c * ca.sum1(ca.log((c + q) / (2 * c)))

    return law, barrier


def solve_indirect(
    ocp: OCP | CompiledOCP,
    *,
    guess: object | None = None,
    segments: int = 10,
    steps: int = 20,
    x0=None,
    params: dict | None = None,
    eps: tuple[float, ...] | None = None,
    newton_steps: int = 8,
    tol: float = 1e-10,
) -> IndirectSolution:
    """Solve the minimum-principle boundary value problem of ``ocp``.

    Smooth minimiser (``'quadratic'``, ``'newton'``): multiple shooting on [t0, t0 + T] in
    ``segments`` equal segments of ``steps`` RK4 steps each, unknowns lam(t0), the
    segment-start (x, lam), the endpoint multipliers nu and T if free; the equations are
    continuity, e(x(T)) = c, lam(T) = dE/dx + (de/dx)' nu and, for a free T,
    H(T) + dE/dT + nu' de/dT = 0.

    Bang-bang minimiser: first the same shooting with the log-barrier smoothing
    L + eps sum -log(1 - v_i^2) (v the control normalised to (-1, 1)) along the
    continuation ``eps`` (default 1, 0.3, 0.1, 0.03, 0.01; 0.01 alone from a ``guess``);
    the sign changes of its switching function give the arc sequence and guesses for a
    switching-time formulation, solved exactly: on arc j u is fixed at a vertex of the box,
    the unknowns are lam(t0), (x, lam) at each switch and the arc durations, with
    sigma_i = 0 at every switch of control i in place of the minimiser. Singular arcs
    (sigma = 0 on an interval) are not handled. Each arc uses ``segments * steps`` steps.

    Without a ``guess`` the shooting starts from lam = 0 and states on a straight line to
    the final state, which suffices for mild problems only; ``guess`` is a direct solution
    (its co-state is estimated by ``costate_estimate``) or an ``IndirectSolution``.
    The system is solved by Ipopt as a square feasibility problem (bounds keep T and the
    arc durations admissible). ``success`` also requires u to minimise H along the result.
    """
    pr = ocp.compile() if isinstance(ocp, OCP) else ocp
    _indirect_checks(pr)
    ham = hamiltonian(pr, newton_steps)
    if ham.u_star is None:
        raise ValueError(f"OCP {pr.name!r}: {ham.reason}")
    if pr.x0_parametric:
        if x0 is None:
            raise ValueError(f"OCP {pr.name!r} has a parametric initial state: pass x0=...")
        x_init = np.asarray(x0, float).ravel()
    else:
        x_init = pr.x0
    p = pr.parameter_vector(params)
    bnd = _Boundary(pr)
    start = _Start(pr, x_init, bnd.ne, guess)
    if ham.kind != "bang_bang":
        flow = _Flow(
            pr, ham, lambda x, lam, p_, t, c: ham.u_star(x, lam, p_, t, ca.DM.zeros(0, 1)), 0, steps
        )
        return _smooth_shooting(pr, flow, bnd, start, p, segments, [], tol)
    if eps is None:
        eps = (1.0, 0.3, 0.1, 0.03, 0.01) if guess is None else (0.01,)
    law, barrier = _smoothed_law(pr, ham)
    flow = _Flow(pr, ham, law, 1, steps, barrier)
    sol = _smooth_shooting(pr, flow, bnd, start, p, segments, list(eps), tol)
    return _switching_shooting(pr, ham, bnd, x_init, p, sol, segments * steps, tol)


class _Start:
    """Initial values for the shooting: ``at(tau)`` gives (x, lam) at normalised times tau,
    with ``T`` and ``nu``, from a guess or (none) a line from x0 to the final state, lam = 0.
    """

    def __init__(self, pr: CompiledOCP, x_init: np.ndarray, ne: int, guess: object | None) -> None:
        fixed = None if isinstance(pr.time, FreeTime) else float(pr.time)
        if guess is None:
            xf = (
                x_init if pr.x_final is None else np.where(np.isnan(pr.x_final), x_init, pr.x_final)
            )
            self._tau = np.array([0.0, 1.0])
            self._x = np.vstack([x_init, xf])
            self._lam = np.zeros((2, pr.nx))
            self.T = fixed if fixed is not None else pr.time.guess
            self.nu = np.zeros(ne)
            return
        lam, nu = (
            (guess.lam, guess.nu)
            if isinstance(guess, IndirectSolution)
            else costate_estimate(guess)
        )
        t = np.asarray(guess.t, float)
        self._tau = (t - t[0]) / (t[-1] - t[0])
        self._x, self._lam = np.asarray(guess.x), np.asarray(lam)
        self.T = fixed if fixed is not None else float(guess.T)
        self.nu = np.asarray(nu, float)

    def at(self, tau: float) -> np.ndarray:
        """[x; lam] at the normalised time tau, linearly interpolated."""
        z = np.hstack([self._x, self._lam])
        return np.array([np.interp(tau, self._tau, col) for col in z.T])


def _smooth_shooting(
    pr, flow: _Flow, bnd: _Boundary, start: _Start, p, M: int, eps: list[float], tol: float
) -> IndirectSolution:
    """Multiple shooting on lam(t0) for a smooth control law (``eps`` its continuation)."""
    nx, ne = pr.nx, bnd.ne
    x_init = start.at(0.0)[:nx]
    free = isinstance(pr.time, FreeTime)
    nv = nx + 2 * nx * (M - 1) + ne + int(free)
    V = ca.MX.sym("V", nv)
    c = ca.MX.sym("c", 1 if eps else 0)
    T = V[-1] if free else float(pr.time)
    Z = [ca.vertcat(ca.DM(x_init), V[:nx])]
    Z += [V[nx + 2 * nx * k : nx + 2 * nx * (k + 1)] for k in range(M - 1)]
    nu = V[nx + 2 * nx * (M - 1) : nx + 2 * nx * (M - 1) + ne]
    G = []
    for k in range(M):
        z_end = flow.phi(Z[k], pr.t0 + T * k / M, T / M, p, c)[0]
        if k < M - 1:
            G.append(Z[k + 1] - z_end)
    x_T, lam_T = z_end[:nx], z_end[nx:]
    G += [bnd.e(x_T, p, T), bnd.transversality(x_T, lam_T, nu, p, T)]
    if free:
        G.append(flow.H_end(z_end, p, pr.t0 + T, c) + bnd.time_condition(x_T, nu, p, T))
    G = ca.vertcat(*G)
    v0 = np.concatenate(
        [start.at(0.0)[nx:]]
        + [start.at(k / M) for k in range(1, M)]
        + [start.nu]
        + ([[start.T]] if free else [])
    )
    lbv, ubv = np.full(nv, -np.inf), np.full(nv, np.inf)
    if free:
        lbv[-1], ubv[-1] = pr.time.lb, pr.time.ub
    solver, args = _root_solver(V, G, v0, lbv, ubv, 0.0, 0.0, tol, c if eps else None)
    for e in eps or [None]:
        out = solver(**args, **({} if e is None else {"p": e}))
        args["x0"] = out["x"]
    v = np.array(out["x"]).ravel()
    g = np.array(out["g"]).ravel()
    T_num = float(v[-1]) if free else float(pr.time)
    z0s = [np.r_[x_init, v[:nx]]] + [
        v[nx + 2 * nx * k : nx + 2 * nx * (k + 1)] for k in range(M - 1)
    ]
    c_num = np.array(eps[-1:], float)
    arcs = [(z0s[k], pr.t0 + T_num * k / M, T_num / M, c_num) for k in range(M)]
    nu_num = v[nx + 2 * nx * (M - 1) : nx + 2 * nx * (M - 1) + ne]
    residual = float(np.max(np.abs(g))) if g.size else 0.0
    method = f"indirect multiple shooting ({M} segments x {flow.steps} RK4 steps)"
    if eps:
        method += f", log-barrier smoothing eps = {eps[-1]:g}"
    return _assemble(pr, flow, bnd, p, arcs, nu_num, T_num, solver.stats(), residual, method, tol)


def _assemble(
    pr,
    flow: _Flow,
    bnd: _Boundary,
    p,
    arcs,
    nu,
    T,
    stats,
    residual: float,
    method: str,
    tol: float,
    switches=None,
) -> IndirectSolution:
    """Integrate the arcs at the solution and collect trajectories, cost and status."""
    nx = pr.nx
    ts, zs, us, Hs, sig, J = [], [], [], [], [], 0.0
    for j, (z0, t0, dt, c) in enumerate(arcs):
        z_end, q, Z = flow.phi(z0, t0, dt, p, c)
        Z = np.array(Z).T
        tt = t0 + dt * np.linspace(0, 1, flow.steps + 1)
        keep = slice(0 if j == 0 else 1, None)
        for tk, zk in zip(tt[keep], Z[keep], strict=True):
            ts.append(tk)
            zs.append(zk)
            us.append(np.array(flow.u(zk, p, tk, c)).ravel())
            Hs.append(float(flow.H_end(zk, p, tk, c)))
            sig.append(np.array(flow.sigma(zk, p, tk, c)).ravel())
        J += float(q)
    x_T = np.array(z_end).ravel()[:nx]
    J += float(bnd.E(x_T, p, T))
    z = np.array(zs)
    success = bool(stats.get("success", False)) and residual <= max(1e3 * tol, 1e-8)
    return IndirectSolution(
        t=np.array(ts),
        x=z[:, :nx],
        u=np.array(us),
        lam=z[:, nx:],
        H=np.array(Hs),
        objective=J,
        T=T,
        success=success,
        status=str(stats.get("return_status", "")),
        method=method,
        residual=residual,
        nu=np.asarray(nu, float),
        switch_times=np.zeros(0) if switches is None else np.asarray(switches, float),
        sigma=np.array(sig),
    )


def _arc_structure(pr: CompiledOCP, ham: Hamiltonian, sol: IndirectSolution, p):
    """Arc controls and switch times from the sign changes of sigma along ``sol``."""
    sig = np.array(
        [
            np.array(ham.sigma(x, u, lam, p, t, ca.DM.zeros(0, 1))).ravel()
            for t, x, u, lam in zip(sol.t, sol.x, sol.u, sol.lam, strict=True)
        ]
    )
    bang = np.where(sig > 0, pr.u_lb, pr.u_ub)
    controls, switches, comps = [bang[0]], [], []
    for k in range(1, len(sol.t)):
        changed = np.flatnonzero(bang[k] != controls[-1])
        for i in changed:
            a, b = sig[k - 1, i], sig[k, i]
            s = sol.t[k - 1] + (sol.t[k] - sol.t[k - 1]) * a / (a - b)
            u_new = controls[-1].copy()
            u_new[i] = bang[k, i]
            controls.append(u_new)
            switches.append(s)
            comps.append(int(i))
    return controls, np.array(switches), comps


def _switching_shooting(
    pr,
    ham: Hamiltonian,
    bnd: _Boundary,
    x_init,
    p,
    smooth: IndirectSolution,
    steps: int,
    tol: float,
) -> IndirectSolution:
    """Switching-time shooting for a bang-bang control, started from a smoothed solution."""
    nx, ne = pr.nx, bnd.ne
    controls, switches, comps = _arc_structure(pr, ham, smooth, p)
    S = len(switches)
    flow = _Flow(pr, ham, lambda x, lam, p_, t, c: c, pr.nu, steps)
    free = isinstance(pr.time, FreeTime)
    nv = nx + 2 * nx * S + (S + 1) + ne
    V = ca.MX.sym("V", nv)
    lam0 = V[:nx]
    Zs = [ca.vertcat(ca.DM(x_init), lam0)] + [
        V[nx + 2 * nx * j : nx + 2 * nx * (j + 1)] for j in range(S)
    ]
    d = V[nx + 2 * nx * S : nx + 2 * nx * S + S + 1]
    nu = V[nx + 2 * nx * S + S + 1 :]
    T = ca.sum1(d)
    G, t_start = [], pr.t0
    for j in range(S + 1):
        z_end = flow.phi(Zs[j], t_start, d[j], p, ca.DM(controls[j]))[0]
        t_start = t_start + d[j]
        if j < S:
            zj = Zs[j + 1]
            sig = ham.sigma(zj[:nx], ca.DM(controls[j]), zj[nx:], p, t_start, ca.DM.zeros(0, 1))
            G += [zj - z_end, sig[comps[j]]]
    x_T, lam_T = z_end[:nx], z_end[nx:]
    G += [bnd.e(x_T, p, T), bnd.transversality(x_T, lam_T, nu, p, T)]
    if free:
        G += [
            flow.H_end(z_end, p, pr.t0 + T, ca.DM(controls[-1]))
            + bnd.time_condition(x_T, nu, p, T),
            T,
        ]
        lbg, ubg = np.r_[np.zeros(nv), pr.time.lb], np.r_[np.zeros(nv), pr.time.ub]
    else:
        G.append(T - float(pr.time))
        lbg = ubg = np.zeros(nv)
    bounds = np.r_[pr.t0, switches, pr.t0 + smooth.T]
    zsw = [
        np.r_[[np.interp(s, smooth.t, col) for col in np.hstack([smooth.x, smooth.lam]).T]]
        for s in switches
    ]
    v0 = np.concatenate([smooth.lam[0], *zsw, np.diff(bounds), smooth.nu])
    lbv = np.r_[np.full(nx + 2 * nx * S, -np.inf), np.zeros(S + 1), np.full(ne, -np.inf)]
    ubv = np.full(nv, np.inf)
    solver, args = _root_solver(V, ca.vertcat(*G), v0, lbv, ubv, lbg, ubg, tol)
    out = solver(**args)
    v = np.array(out["x"]).ravel()
    residual = float(np.max(np.abs(np.array(out["g"]).ravel()[:nv])))
    dn = v[nx + 2 * nx * S : nx + 2 * nx * S + S + 1]
    z0s = [np.r_[x_init, v[:nx]]] + [v[nx + 2 * nx * j : nx + 2 * nx * (j + 1)] for j in range(S)]
    starts = pr.t0 + np.r_[0.0, np.cumsum(dn)[:-1]]
    arcs = [(z0s[j], starts[j], dn[j], controls[j]) for j in range(S + 1)]
    method = (
        f"indirect switching-time shooting ({S + 1} arcs x {steps} RK4 steps) from a "
        f"log-barrier smoothing continuation"
    )
    sol = _assemble(
        pr,
        flow,
        bnd,
        p,
        arcs,
        v[nx + 2 * nx * S + S + 1 :],
        float(dn.sum()),
        solver.stats(),
        residual,
        method,
        tol,
        switches=starts[1:],
    )
    gap = _minimum_gap(pr, ham, sol, p)
    if gap > 1e-6 * max(1.0, float(np.max(np.abs(sol.H)))):
        sol.success = False
        sol.status += f"; arc structure inconsistent: u misses min H by {gap:.2e}"
    return sol


def _minimum_gap(pr: CompiledOCP, ham: Hamiltonian, sol: IndirectSolution, p) -> float:
    """max over the trajectory of H(x, u, lam) - H(x, u*(x, lam), lam)."""
    r = ca.DM.zeros(0, 1)
    gaps = [
        float(ham.H(x, u, lam, p, t, r) - ham.H(x, ham.u_star(x, lam, p, t, r), lam, p, t, r))
        for t, x, u, lam in zip(sol.t, sol.x, sol.u, sol.lam, strict=True)
    ]
    return max(gaps)


# ---------------------------------------------------------------------------------------
# Checking a direct solution
# ---------------------------------------------------------------------------------------


def costate_estimate(solution) -> tuple[np.ndarray, np.ndarray]:
    """The co-state at the nodes of a direct solution and the endpoint multipliers nu.

    A multiplier is the sensitivity of the optimal cost to its constraint: with CasADi's
    Lagrangian J + lam_g' g and the continuity row g_k = (x_{k+1} - x_end,k) / x_scale,
    perturbing g_k by d moves x_{k+1} by x_scale d, so lam(t_{k+1}) = dJ*/dx_{k+1} =
    -lam_g[gap k] / x_scale (multiple shooting and collocation alike); likewise
    lam(t0) = -lam_g[x0] / x_scale (or -lam_x / x_scale of a free x_0), and nu = lam_g[e].
    """
    nlp, res = solution.nlp, solution.result
    gaps = sorted((s for s in nlp.g_slots if s.kind == "gap"), key=lambda s: s.tau)
    N = len(solution.t) - 1
    if len(gaps) != N:
        raise ValueError(
            f"the co-state estimate needs one continuity ('gap') constraint per interval, "
            f"found {len(gaps)} for N = {N}: use multiple shooting or collocation"
        )
    sc = np.asarray(nlp.x_scale, float)
    x0 = [s for s in nlp.g_slots if s.kind == "x0"]
    if x0:
        lam0 = -res.lam_g[x0[0].index] / sc
    else:
        first = min((s for s in nlp.w_slots if s.kind == "x"), key=lambda s: s.tau)
        lam0 = -res.lam_x[first.index] / sc
    lam = np.vstack([lam0] + [-res.lam_g[s.index] / sc for s in gaps])
    e = [s.index for s in nlp.g_slots if s.kind == "e"]
    nu = res.lam_g[np.concatenate(e)] if e else np.zeros(0)
    return lam, nu


@dataclass
class PontryaginCheck:
    """How well a direct solution satisfies the minimum principle.

    ``lam`` is the co-state estimate at the node times ``t``; ``H`` is evaluated at the
    interval midpoints ``t_mid`` (x from the dense trajectory, lam averaged over the two
    nodes, u the solution's control there). ``u_gap`` = max_k [H(u_k) - min_{u in box} H]
    >= 0; ``H_deviation`` = max_k |H_k - H_ref| with H_ref the mean of H (fixed T) or
    -(dE/dT + nu' de/dT) (free T; -1 for minimum time, i.e. the classical H = 0), NaN for a
    non-autonomous problem, where H need not be constant. ``passed`` compares both with
    ``tol`` (absolute, in the units of the cost rate).
    """

    t: np.ndarray
    lam: np.ndarray
    nu: np.ndarray
    t_mid: np.ndarray
    H: np.ndarray
    u_gap: float
    H_ref: float
    H_deviation: float
    autonomous: bool
    free_time: bool
    tol: float

    @property
    def passed(self) -> bool:
        H_ok = not self.autonomous or self.H_deviation <= self.tol
        return bool(self.u_gap <= self.tol and H_ok)

    def summary(self) -> str:
        """One line per condition."""
        what = "H + dE/dT + nu' de/dT" if self.free_time else "H - mean H"
        H_line = (
            f"max |{what}| = {self.H_deviation:.3e}"
            if self.autonomous
            else "H constancy not checked (non-autonomous)"
        )
        return "\n".join(
            [
                f"minimum condition: max H(u) - min H = {self.u_gap:.3e}",
                H_line,
                f"{'passed' if self.passed else 'FAILED'} at tol = {self.tol:g}",
            ]
        )


def _box_samples(lb: np.ndarray, ub: np.ndarray, samples: int) -> np.ndarray:
    """A tensor grid over the control box (at most ~10^4 points), shape (nu, count)."""
    per_axis = max(2, min(samples, int(round(1e4 ** (1 / lb.size)))))
    axes = [np.linspace(lo, hi, per_axis) for lo, hi in zip(lb, ub, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=0).reshape(lb.size, -1)


def _H_columns(ham: Hamiltonian, x, u, lam, p, t, r) -> np.ndarray:
    """H at the points given as columns of x, u, lam, t, r (p shared)."""
    return np.array(ham.H.map(x.shape[1])(x, u, lam, p, t, r)).ravel()


def check_pontryagin(solution, tol: float = 1e-3, samples: int = 101) -> PontryaginCheck:
    """Check a direct solution (multiple shooting, collocation) against the minimum principle.

    The minimum of H over the control box at each midpoint is taken over the solution's
    own control, the symbolic minimiser u*(x, lam) of ``hamiltonian`` and, when the box is
    finite, a grid of ``samples`` points per control axis. Path constraints are rejected:
    their multipliers would enter the Hamiltonian.
    """
    pr, nlp = solution.nlp.prob, solution.nlp
    if pr.h.numel_out(0):
        raise ValueError(
            f"OCP {pr.name!r} has path constraints: the minimum condition over the control "
            "box alone does not apply (their multipliers enter the Hamiltonian)"
        )
    ham = hamiltonian(pr)
    lam, nu = costate_estimate(solution)
    t = np.asarray(solution.t, float)
    t_mid = 0.5 * (t[:-1] + t[1:])
    N = t_mid.size
    x_mid = np.asarray(solution.state(t_mid)).reshape(N, pr.nx).T
    u_mid = np.asarray(solution.control(t_mid)).reshape(N, pr.nu).T
    lam_mid = 0.5 * (lam[:-1] + lam[1:]).T
    p = np.asarray(solution.p)[nlp.param_slices["p"]]
    r = pr.reference_samples(t_mid).T
    tm = t_mid[None, :]
    H = _H_columns(ham, x_mid, u_mid, lam_mid, p, tm, r)
    H_min = H.copy()
    if ham.u_star is not None:
        u_opt = np.array(ham.u_star.map(N)(x_mid, lam_mid, p, tm, r))
        H_min = np.minimum(H_min, _H_columns(ham, x_mid, u_opt, lam_mid, p, tm, r))
    box = np.all(np.isfinite(pr.u_lb)) and np.all(np.isfinite(pr.u_ub))
    if ham.u_star is None and not box:
        raise ValueError(
            f"OCP {pr.name!r}: {ham.reason}, and the control box is not finite "
            "to sample the minimum of H"
        )
    if box:
        U = _box_samples(pr.u_lb, pr.u_ub, samples)
        C = U.shape[1]
        X, Lam, Tm, R = (np.repeat(a, C, axis=1) for a in (x_mid, lam_mid, tm, r))
        Hs = _H_columns(ham, X, np.tile(U, N), Lam, p, Tm, R).reshape(N, C)
        H_min = np.minimum(H_min, Hs.min(axis=1))
    free = isinstance(pr.time, FreeTime)
    if free:
        bnd = _Boundary(pr)
        H_ref = -float(bnd.time_condition(solution.x[-1], nu, p, solution.T))
    else:
        H_ref = float(np.mean(H))
    return PontryaginCheck(
        t=t,
        lam=lam,
        nu=nu,
        t_mid=t_mid,
        H=H,
        u_gap=float(np.max(H - H_min)),
        H_ref=H_ref,
        H_deviation=float(np.max(np.abs(H - H_ref))) if ham.autonomous else float("nan"),
        autonomous=ham.autonomous,
        free_time=free,
        tol=tol,
    )
