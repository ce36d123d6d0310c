"""Linear-quadratic regulators from the Riccati equations (scipy), and linearisation.

Continuous:   P A + A'P - P B R^-1 B'P + Q = 0,            K = R^-1 B'P,  u = -K x.
Discrete:     P = A'PA - (A'PB + S)(R + B'PB)^-1 (B'PA + S') + Q,  K = (R + B'PB)^-1 (B'PA + S').
Finite horizon: -P' = P A + A'P - P B R^-1 B'P + Q, P(T) = Qf (integrated backward), or the
discrete recursion P_k from P_N = Qf.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from nmpc.ocp.problem import OCP, CompiledOCP
from nmpc.ocp.validate import array, bounds, choice, finite_vector, given, positive, real

from .controller import Controller, StepInfo


def continuous_lqr(A, B, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """(K, P) of the infinite-horizon continuous LQR."""
    A, B, Q, R = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, Q, R))
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P), P


def discrete_lqr(A, B, Q, R, S=None) -> tuple[np.ndarray, np.ndarray]:
    """(K, P) of the infinite-horizon discrete LQR with stage cost x'Qx + 2x'Su + u'Ru."""
    A, B, Q, R = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, Q, R))
    S = np.zeros((A.shape[0], B.shape[1])) if S is None else np.asarray(S, float)
    P = solve_discrete_are(A, B, Q, R, s=S)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + S.T)
    return K, P


def discretize(A, B, Q, R, dt: float) -> tuple[np.ndarray, ...]:
    """Exact zero-order-hold discretisation of x' = Ax + Bu with the sampled cost.

    Returns (Ad, Bd, Qd, Rd, Sd) such that over one interval with u held,
    x+ = Ad x + Bd u and int_0^dt x'Qx + u'Ru dt = x'Qd x + 2 x'Sd u + u'Rd u
    (Van Loan's block matrix exponential).
    """
    A, B, Q, R = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, Q, R))
    n, m = B.shape
    F = np.zeros((n + m, n + m))
    F[:n, :n], F[:n, n:] = A, B
    W = np.zeros((n + m, n + m))
    W[:n, :n], W[n:, n:] = Q, R
    # Van Loan: expm([[-F', W], [0, F]] dt) = [[., G12], [0, G22]]; M = G22' G12
    big = np.zeros((2 * (n + m), 2 * (n + m)))
    big[: n + m, : n + m] = -F.T
    big[: n + m, n + m :] = W
    big[n + m :, n + m :] = F
    E = expm(big * dt)
    G22 = E[n + m :, n + m :]
    M = G22.T @ E[: n + m, n + m :]
    M = 0.5 * (M + M.T)
    return G22[:n, :n], G22[:n, n:], M[:n, :n], M[n:, n:], M[:n, n:]


@dataclass
class FiniteHorizonLQR:
    """Time-varying gains K(t) = R^-1 B' P(t) from the differential Riccati equation."""

    times: np.ndarray
    P: np.ndarray
    K: np.ndarray

    def gain(self, t: float) -> np.ndarray:
        """K(t), linearly interpolated between the stored times."""
        i = int(np.clip(np.searchsorted(self.times, t) - 1, 0, len(self.times) - 2))
        a = np.clip((t - self.times[i]) / (self.times[i + 1] - self.times[i]), 0.0, 1.0)
        return (1 - a) * self.K[i] + a * self.K[i + 1]


def finite_horizon_lqr(A, B, Q, R, Qf, T: float, samples: int = 201) -> FiniteHorizonLQR:
    """Integrate -P' = PA + A'P - PBR^-1B'P + Q backward from P(T) = Qf (rtol 1e-10)."""
    A, B, Q, R, Qf = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, Q, R, Qf))
    n = A.shape[0]
    Rinv_Bt = np.linalg.solve(R, B.T)

    def rhs(t, p):
        P = p.reshape(n, n)
        return -(P @ A + A.T @ P - P @ B @ Rinv_Bt @ P + Q).ravel()

    ts = np.linspace(T, 0.0, samples)
    out = solve_ivp(rhs, (T, 0.0), Qf.ravel(), t_eval=ts, rtol=1e-10, atol=1e-12)
    P = out.y.T.reshape(-1, n, n)[::-1]
    K = np.einsum("ij,tjk->tik", Rinv_Bt, P)
    return FiniteHorizonLQR(ts[::-1], P, K)


def discrete_riccati_recursion(A, B, Q, R, Qf, N: int, S=None):
    """P_N = Qf, P_k from the discrete Riccati recursion; returns (K_0..K_{N-1}, P_0..P_N)."""
    A, B, Q, R, Qf = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, Q, R, Qf))
    S = np.zeros((A.shape[0], B.shape[1])) if S is None else np.asarray(S, float)
    P = [Qf]
    Ks = []
    for _ in range(N):
        Pn = P[0]
        K = np.linalg.solve(R + B.T @ Pn @ B, B.T @ Pn @ A + S.T)
        P.insert(0, Q + A.T @ Pn @ A - (A.T @ Pn @ B + S) @ K)
        Ks.insert(0, K)
    return np.array(Ks), np.array(P)


def linearize(ocp: OCP | CompiledOCP, x_ref, u_ref, params: dict | None = None, t: float = 0.0):
    """A = df/dx, B = df/du at (x_ref, u_ref); Q = 1/2 d2L/dx2, R = 1/2 d2L/du2 and
    S = 1/2 d2L/dxdu of the running cost; Ql, Rl, Sl the same of the stage cost."""
    prob = ocp.compile() if isinstance(ocp, OCP) else ocp
    x = ca.SX.sym("x", prob.nx)
    u = ca.SX.sym("u", prob.nu)
    p = prob.parameter_vector(params)
    r = np.zeros(prob.nr) if not prob.nr else prob.reference_samples(np.array([t]))[0]
    f = prob.f(x, u, p, t, r)
    L = prob.L(x, u, p, t, r)
    l = prob.l(x, u, p, t, r)
    fn = ca.Function(
        "lin",
        [x, u],
        [
            ca.jacobian(f, x),
            ca.jacobian(f, u),
            ca.hessian(L, x)[0],
            ca.hessian(L, u)[0],
            ca.jacobian(ca.gradient(L, x), u),
            ca.hessian(l, x)[0],
            ca.hessian(l, u)[0],
            ca.jacobian(ca.gradient(l, x), u),
        ],
    )
    out = [np.array(v) for v in fn(np.asarray(x_ref, float), np.asarray(u_ref, float))]
    A, B = out[0], out[1]
    Q, R, S = 0.5 * out[2], 0.5 * out[3], 0.5 * out[4]
    Ql, Rl, Sl = 0.5 * out[5], 0.5 * out[6], 0.5 * out[7]
    return Linearization(A, B, Q, R, S, Ql, Rl, Sl)


@dataclass
class Linearization:
    """x' = A dx + B du; running cost dx'Q dx + 2 dx'S du + du'R du; stage cost Ql, Rl, Sl."""

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    S: np.ndarray
    Ql: np.ndarray
    Rl: np.ndarray
    Sl: np.ndarray

    def discrete(self, dt: float) -> tuple[np.ndarray, ...]:
        """(Ad, Bd, Qd, Rd, Sd) of the sampled-data problem with interval dt: the integrated
        running cost (exact ZOH, cross terms S of L ignored only if zero) plus the stage cost."""
        if np.any(self.S):
            raise ValueError("linearize: running costs with x-u cross terms are not supported")
        Ad, Bd, Qd, Rd, Sd = discretize(self.A, self.B, self.Q, self.R, dt)
        return Ad, Bd, Qd + self.Ql, Rd + self.Rl, Sd + self.Sl


class LQR(Controller):
    """u = u_ref - K (x - x_ref), clipped to the control bounds; K may vary with time.

    ``LQR.from_ocp(ocp, target, dt, kind)`` linearises the OCP at ``target = (x_ref, u_ref)``:
    'continuous' (algebraic Riccati, K = R^-1 B'P), 'discrete' (the sampled-data problem with
    period dt, DARE) or 'finite' (differential Riccati over the OCP's horizon, K(t)).
    """

    def __init__(
        self,
        K,
        x_ref,
        u_ref,
        dt: float,
        u_lb=None,
        u_ub=None,
        P=None,
        schedule: FiniteHorizonLQR | None = None,
        t0: float = 0.0,
    ) -> None:
        self.t0 = real(t0, "t0")
        self.K = np.atleast_2d(array(K, "K"))
        if self.K.ndim != 2 or not np.isfinite(self.K).all():
            raise ValueError(f"K must be a finite (nu, nx) matrix, got shape {self.K.shape}")
        self.nu, self.nx = self.K.shape
        self.x_ref = finite_vector(x_ref, "x_ref", self.nx)
        self.u_ref = finite_vector(u_ref, "u_ref", self.nu)
        self.dt = positive(dt, "dt")
        self.u_lb, self.u_ub = bounds(u_lb, u_ub, "u", self.nu)
        self.P = P
        self.schedule = schedule
        self.last = StepInfo()

    def _repr_rows(self) -> list[tuple[str, str]]:
        gain = "constant K" if self.schedule is None else "time-varying K(t) (finite horizon)"
        bounded = np.isfinite(self.u_lb).any() or np.isfinite(self.u_ub).any()
        return [
            ("law", f"u = u_ref - K (x - x_ref), {gain}"),
            ("bounds", "clipped to the control bounds" if bounded else "no control bounds"),
        ]

    @classmethod
    def from_ocp(cls, ocp, target, dt: float, kind: str = "discrete", params=None) -> LQR:
        dt = positive(dt, "dt")
        choice(kind, "kind", ("continuous", "discrete", "finite"))
        if not isinstance(target, (tuple, list)) or len(target) != 2:
            raise TypeError(f"target must be a pair (x_ref, u_ref), got {given(target)}")
        prob = ocp.compile() if isinstance(ocp, OCP) else ocp
        x_ref = finite_vector(target[0], "target state", prob.nx)
        u_ref = finite_vector(target[1], "target control", prob.nu)
        lin = linearize(prob, x_ref, u_ref, params)
        limits = dict(u_lb=prob.u_lb, u_ub=prob.u_ub)
        if kind == "continuous":
            K, P = continuous_lqr(lin.A, lin.B, lin.Q + lin.Ql / dt, lin.R + lin.Rl / dt)
            return cls(K, x_ref, u_ref, dt, P=P, **limits)
        if kind == "discrete":
            K, P = discrete_lqr(*lin.discrete(dt))
            return cls(K, x_ref, u_ref, dt, P=P, **limits)
        # kind == 'finite'
        if prob.free_final_time:
            raise ValueError("a finite-horizon LQR needs a fixed horizon")
        T = float(prob.time)
        x = ca.SX.sym("x", prob.nx)
        p = prob.parameter_vector(params)
        Qf = np.array(
            ca.evalf(
                ca.substitute(
                    0.5 * ca.hessian(prob.E(x, p, T, np.zeros(prob.nr)), x)[0], x, ca.DM(x_ref)
                )
            )
        )
        sched = finite_horizon_lqr(lin.A, lin.B, lin.Q + lin.Ql / dt, lin.R + lin.Rl / dt, Qf, T)
        return cls(sched.K[0], x_ref, u_ref, dt, schedule=sched, t0=prob.t0, **limits)

    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        x = finite_vector(x, "measured state", self.nx)
        K = self.K if self.schedule is None else self.schedule.gain(real(t, "t") - self.t0)
        u = self.u_ref - K @ (x - self.x_ref)
        return np.clip(u, self.u_lb, self.u_ub)
