"""Explicit Runge-Kutta integrators shared by the shooting-type transcriptions.

One step over an interval of length h from x with M substeps of h/M of the tableau (A, b, c):

    k_i = F(x + (h/M) sum_j A_ij k_j, s0 + c_i / M),   x+ = x + (h/M) sum_i b_i k_i,

where F(x, s) returns [f; L] at the normalised interval time s, so the running cost is
integrated as an augmented state q' = L by the same rule. 'interval' packs one step into an
SX function of the controls and references at the evaluation fractions: called on SX it is
inlined (expanded), called on MX it stays one call node per interval.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from nmpc.ocp.validate import choice, integer

TABLEAUS: dict[str, tuple[list[list[float]], list[float], list[float]]] = {
    "euler": ([[0.0]], [1.0], [0.0]),
    "midpoint": ([[0.0, 0.0], [0.5, 0.0]], [0.0, 1.0], [0.0, 0.5]),
    "rk4": (
        [[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]],
        [1 / 6, 1 / 3, 1 / 3, 1 / 6],
        [0.0, 0.5, 0.5, 1.0],
    ),
}

Rhs = Callable[[ca.SX, float], tuple[ca.SX, ca.SX]]


class RungeKutta:
    """Fixed-step explicit Runge-Kutta with ``substeps`` steps per interval."""

    def __init__(self, method: str = "rk4", substeps: int = 1) -> None:
        self.method = choice(method, "Runge-Kutta method", TABLEAUS)
        self.substeps = integer(substeps, "substeps", minimum=1)
        self.A, self.b, self.c = (np.asarray(a, float) for a in TABLEAUS[method])

    def __repr__(self) -> str:
        return f"RungeKutta({self.method!r}, substeps={self.substeps})"

    def fractions(self) -> np.ndarray:
        """Normalised times in [0, 1] where the right-hand side is evaluated."""
        M = self.substeps
        s = [(j + ci) / M for j in range(M) for ci in self.c]
        return np.unique(np.round(np.append(s, 1.0), 12))

    def step(self, rhs: Rhs, x: ca.SX, h) -> tuple[ca.SX, ca.SX, list[tuple[float, ca.SX]]]:
        """Integrate over one interval; return x+, the cost integral and substep states."""
        M = self.substeps
        hs = h / M
        q = ca.SX(0)
        substates = []
        for j in range(M):
            ks, ls = [], []
            for i in range(len(self.c)):
                xi = x
                for jj in range(i):
                    if self.A[i, jj] != 0:
                        xi = xi + hs * self.A[i, jj] * ks[jj]
                fx, lx = rhs(xi, (j + self.c[i]) / M)
                ks.append(fx)
                ls.append(lx)
            x = x + hs * sum(self.b[i] * ks[i] for i in range(len(ks)) if self.b[i] != 0)
            q = q + hs * sum(self.b[i] * ls[i] for i in range(len(ls)) if self.b[i] != 0)
            substates.append(((j + 1) / M, x))
        return x, q, substates

    def chain(self, ctx) -> IntervalChain:
        """The interval functions of this integrator for the problem of ``ctx``."""
        return IntervalChain(self, ctx)


class IntervalChain:
    """One RK interval as an SX function, specialised and cached for a transcription.

    Phi(x, c, [p], [t], [h], [R]) -> (x+, q) integrates one interval of length h from time
    t with the controls U = reshape(c, nu, m) B at the integrator's evaluation fractions
    (B numeric, m x n_fractions: ones(1, n) for a held control, basis values for a
    polynomial one) and the references R there; X = Psi(same inputs) holds the states at
    the substep ends (apart, so that derivatives of MX calls of Phi need not carry X).
    Inputs the problem does not use are left out and a fixed h is folded in: MX
    derivatives of a call grow with its inputs (a dense single-shooting Hessian builds
    three times faster this way). Called on SX a function is inlined (expanded); on MX it
    stays one call node per interval.
    """

    def __init__(self, rk: RungeKutta, ctx) -> None:
        pr = ctx.prob
        self.rk, self.ctx = rk, ctx
        self.fractions = rk.fractions()
        x, u, p, t, r = pr.f.sx_in()
        rates = ca.vertcat(pr.f(x, u, p, t, r), pr.L(x, u, p, t, r))
        self.timed = bool(ca.depends_on(rates, t))
        self._cache: dict[tuple, tuple[ca.Function, ca.Function]] = {}

    def _functions(self, B: np.ndarray, h: float | None) -> tuple[ca.Function, ca.Function]:
        key = (B.shape, B.tobytes(), h)
        if key in self._cache:
            return self._cache[key]
        pr, fr = self.ctx.prob, self.fractions
        col = {float(s): i for i, s in enumerate(fr)}
        x = ca.SX.sym("x", pr.nx)
        c = ca.SX.sym("c", pr.nu * B.shape[0])
        U = ca.mtimes(ca.reshape(c, pr.nu, B.shape[0]), ca.DM(B))
        p, t, hs = ca.SX.sym("p", pr.np_), ca.SX.sym("t"), ca.SX.sym("h")
        R = ca.SX.sym("r", pr.nr, fr.size)
        step = hs if h is None else h

        def rhs(xs: ca.SX, s: float) -> tuple[ca.SX, ca.SX]:
            i = col[round(float(s), 12)]
            args = (xs, U[:, i], p, t + s * step if self.timed else 0.0, R[:, i])
            return pr.f(*args), pr.L(*args)

        x_next, q, subs = self.rk.step(rhs, x, step)
        names = self._inputs(h is None)
        syms = {"x": x, "c": c, "p": p, "t": t, "h": hs, "r": R}
        args = [syms[n] for n in names]
        X = ca.horzcat(*[xs for _, xs in subs])
        fns = (
            ca.Function("interval", args, [x_next, q], names, ["xf", "q"]),
            ca.Function("substates", args, [X], names, ["xs"]),
        )
        self._cache[key] = fns
        return fns

    def _inputs(self, free_h: bool) -> list[str]:
        pr = self.ctx.prob
        names = ["x", "c"]
        names += ["p"] if pr.np_ else []
        names += ["t"] if self.timed else []
        names += ["h"] if free_h else []
        names += ["r"] if pr.nr else []
        return names

    def across(self, k: int, x, c, B: np.ndarray):
        """Integrate interval k from x with the control coefficients c (U = c B); return
        x+, the cost integral and the substep states [(s, x_s)]."""
        ctx = self.ctx
        h = ctx.h(k)
        fixed = isinstance(h, (int, float))
        B = np.round(np.asarray(B, float), 12)  # equal in exact arithmetic: one function
        phi, psi = self._functions(B, round(float(h), 14) if fixed else None)
        values = {
            "x": x,
            "c": ca.vec(c),
            "p": ctx.p,
            "t": ctx.time(ctx.tau(k, 0.0)),
            "h": h,
            "r": ca.horzcat(*[ctx.reference(ctx.tau(k, float(s))) for s in self.fractions]),
        }
        args = [values[n] for n in phi.name_in()]
        x_next, q = phi(*args)
        X = psi(*args)
        M = self.rk.substeps
        return x_next, q, [((j + 1) / M, X[:, j]) for j in range(M)]


def as_integrator(integrator: RungeKutta | str | None, substeps: int = 1) -> RungeKutta:
    """Accept an integrator object or the name of a tableau."""
    if integrator is None:
        return RungeKutta("rk4", substeps)
    if isinstance(integrator, RungeKutta):
        return integrator
    if isinstance(integrator, str):
        return RungeKutta(integrator, substeps)
    raise TypeError(f"integrator must be a RungeKutta or a name, got {type(integrator).__name__}")
