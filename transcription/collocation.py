"""Direct collocation on Legendre or Radau points of any degree 1 to 9.

On interval k the state is the Lagrange polynomial through x_k = X_k0 and the collocation
states X_k1..X_kd at tau_1..tau_d; the control is held, u(t) = u_k. With the basis l_r:
  collocation  h_k f(X_kj, u_k, t_kj) = sum_r l_r'(tau_j) X_kr,   j = 1..d,
  continuity   x_{k+1} = sum_r l_r(1) X_kr,
  cost         integral of L over the interval = h_k sum_j (int_0^1 l_j) L(X_kj, u_k, t_kj).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from .base import Context, Transcription, register


def collocation_coefficients(degree: int, scheme: str) -> tuple[np.ndarray, ...]:
    """Points tau (with tau_0 = 0), derivative matrix C[r, j] = l_r'(tau_j) and end values
    D[r] = l_r(1) of the basis on tau_0..tau_d, and quadrature weights B[j] = int_0^1 m_j
    of the basis m_j on the collocation points tau_1..tau_d alone (B[0] = 0), so the
    quadrature uses only the values of L where the dynamics are collocated."""
    tau = np.append(0.0, ca.collocation_points(degree, scheme))
    d = degree
    C = np.zeros((d + 1, d + 1))
    D = np.zeros(d + 1)
    B = np.zeros(d + 1)
    for r in range(d + 1):
        basis = np.poly1d([1.0])
        for j in range(d + 1):
            if j != r:
                basis *= np.poly1d([1.0, -tau[j]]) / (tau[r] - tau[j])
        D[r] = basis(1.0)
        C[r] = np.polyder(basis)(tau)
    for j in range(1, d + 1):
        m = np.poly1d([1.0])
        for i in range(1, d + 1):
            if i != j:
                m *= np.poly1d([1.0, -tau[i]]) / (tau[j] - tau[i])
        B[j] = np.polyint(m)(1.0)
    return tau, C, D, B


@register("collocation")
class Collocation(Transcription):
    """Direct collocation with ``degree`` points of ``scheme`` ('legendre' or 'radau')."""

    def __init__(
        self,
        N: int = 50,
        grid: Sequence[float] | None = None,
        degree: int = 3,
        scheme: str = "legendre",
        path_at_collocation_points: bool = False,
    ) -> None:
        super().__init__(N, grid)
        if scheme not in ("legendre", "radau"):
            raise ValueError(f"collocation scheme must be 'legendre' or 'radau', got {scheme!r}")
        if not isinstance(degree, (int, np.integer)) or not 1 <= degree <= 9:
            raise ValueError(f"collocation degree must be an integer from 1 to 9, got {degree!r}")
        self.degree = int(degree)
        self.scheme = scheme
        self.path_at_collocation_points = path_at_collocation_points
        self._coef = collocation_coefficients(self.degree, scheme)

    def build(self, ctx: Context) -> None:
        tau_c, C, D, B = self._coef
        d = self.degree
        sc = ca.DM(ctx.prob.x_scale)
        x = ctx.initial_node()
        for k in range(ctx.N):
            t_k = ctx.tau(k, 0.0)
            u = ctx.interval_control(k, x)
            X = [x] + [ctx.state(ctx.tau(k, tau_c[j])) for j in range(1, d + 1)]
            h = ctx.h(k)
            eqs = []
            for j in range(1, d + 1):
                tj = ctx.tau(k, tau_c[j])
                xp = sum(C[r, j] * X[r] for r in range(d + 1))
                eqs.append((h * ctx.dynamics(X[j], u, tj) - xp) / sc)
                ctx.add_cost(h * B[j] * ctx.running_cost(X[j], u, tj))
                if self.path_at_collocation_points:
                    ctx.path(X[j], u, tj)
            ctx.b.constraint(ca.vertcat(*eqs), 0, 0, "colloc", t_k)
            ctx.node(x, u)
            ctx.fine(t_k, x, u)
            for j in range(1, d + 1):
                if tau_c[j] < 1.0:
                    ctx.fine(ctx.tau(k, tau_c[j]), X[j], u)
            x_end = sum(D[r] * X[r] for r in range(d + 1))
            x = ctx.state(ctx.tau(k + 1, 0.0), defer=True)
            ctx.gap(x, x_end, ctx.tau(k + 1, 0.0))
        ctx.terminal_stage(x, u)
