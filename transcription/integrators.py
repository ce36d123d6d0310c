"""Explicit Runge-Kutta integrators shared by the shooting-type transcriptions.

One step over an interval of length h from x with M substeps of h/M of the tableau (A, b, c):

    k_i = F(x + (h/M) sum_j A_ij k_j, s0 + c_i / M),   x+ = x + (h/M) sum_i b_i k_i,

where F(x, s) returns [f; L] at the normalised interval time s, so the running cost is
integrated as an augmented state q' = L by the same rule.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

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
        if method not in TABLEAUS:
            raise ValueError(f"unknown Runge-Kutta method {method!r}; choose from {list(TABLEAUS)}")
        if not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        self.method = method
        self.substeps = int(substeps)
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


def as_integrator(integrator: RungeKutta | str | None, substeps: int = 1) -> RungeKutta:
    """Accept an integrator object or the name of a tableau."""
    if integrator is None:
        return RungeKutta("rk4", substeps)
    if isinstance(integrator, RungeKutta):
        return integrator
    if isinstance(integrator, str):
        return RungeKutta(integrator, substeps)
    raise TypeError(f"integrator must be a RungeKutta or a name, got {type(integrator).__name__}")
