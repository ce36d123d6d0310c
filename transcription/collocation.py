"""Direct collocation on Legendre or Radau points of any degree 1 to 9.

On interval k the state is the Lagrange polynomial through x_k = X_k0 and the collocation
states X_k1..X_kd at tau_1..tau_d. The control is either held, u(t) = u_k
(``controls='interval'``), or the Lagrange polynomial of degree d - 1 through the control
values U_k1..U_kd at the collocation points (``controls='points'``, as GPOPS-II and PSOPT
place it). With the state basis l_r and u_j = u_k or U_kj:
  collocation  h_k f(X_kj, u_j, t_kj) = sum_r l_r'(tau_j) X_kr,   j = 1..d,
  continuity   x_{k+1} = sum_r l_r(1) X_kr,
  cost         integral of L over the interval = h_k sum_j (int_0^1 m_j) L(X_kj, u_j, t_kj),
with m_j the Lagrange basis on tau_1..tau_d. A held control limits the objective to the
O(h^2) of a piecewise-constant control; controls at the points keep the order of the
collocation scheme (2d for Legendre, 2d - 1 for Radau, on smooth problems).
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from .base import Context, Transcription, register


def lagrange_basis(points: np.ndarray, s):
    """[m_0(s), ..., m_{n-1}(s)], m_j(s) = prod_{i != j} (s - p_i) / (p_j - p_i), for a
    number, an array or a symbol s."""
    out = []
    for j, pj in enumerate(points):
        m = 1 + 0 * s
        for i, pi in enumerate(points):
            if i != j:
                m = m * ((s - pi) / (pj - pi))
        out.append(m)
    return out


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
    """Direct collocation with ``degree`` points of ``scheme`` ('legendre' or 'radau').

    ``controls='points'`` puts the control at the collocation points, a polynomial on each
    interval (the order of the scheme); ``'interval'`` holds it on each interval (what a
    sampled plant does). The default (None) is 'points' for OCP solves and 'interval' for
    MPC ('for_mpc'). ``path_at_collocation_points`` imposes the path constraints at the
    collocation points as well as at the nodes.
    """

    def __init__(
        self,
        N: int = 50,
        grid: Sequence[float] | None = None,
        degree: int = 3,
        scheme: str = "legendre",
        path_at_collocation_points: bool = False,
        controls: str | None = None,
    ) -> None:
        super().__init__(N, grid)
        if scheme not in ("legendre", "radau"):
            raise ValueError(f"collocation scheme must be 'legendre' or 'radau', got {scheme!r}")
        if not isinstance(degree, (int, np.integer)) or not 1 <= degree <= 9:
            raise ValueError(f"collocation degree must be an integer from 1 to 9, got {degree!r}")
        if controls not in (None, "points", "interval"):
            raise ValueError(f"controls must be 'points' or 'interval', got {controls!r}")
        self.degree = int(degree)
        self.scheme = scheme
        self.path_at_collocation_points = path_at_collocation_points
        self.controls = controls
        self._coef = collocation_coefficients(self.degree, scheme)

    @property
    def at_points(self) -> bool:
        """Whether the control is a polynomial through the collocation points."""
        return self.controls in (None, "points")

    def for_mpc(self) -> Collocation:
        return self.replace(controls="interval") if self.controls is None else self

    def build(self, ctx: Context) -> None:
        tau_c, C, D, B = self._coef
        d = self.degree
        sc = ca.DM(ctx.prob.x_scale)
        start, end = lagrange_basis(tau_c[1:], 0.0), lagrange_basis(tau_c[1:], 1.0)
        Cm, Dm = ca.DM(C[:, 1:]), ca.DM(D)
        x = ctx.initial_node()
        for k in range(ctx.N):
            t_k = ctx.tau(k, 0.0)
            if self.at_points:
                if k:
                    ctx.stage()
                U = [ctx.control(ctx.tau(k, tau_c[j])) for j in range(1, d + 1)]
                u = sum(m * Uj for m, Uj in zip(start, U, strict=True))
                ctx.path(x, u, t_k, first=k == 0)
                ctx.coefficients.append(ca.horzcat(*U))
            else:
                u = ctx.interval_control(k, x)
                U = [u] * d
            X = [x] + [ctx.state(ctx.tau(k, tau_c[j])) for j in range(1, d + 1)]
            Xm = ca.horzcat(*X)
            XP = ca.mtimes(Xm, Cm)  # column j - 1: sum_r C[r, j] X_r
            h = ctx.h(k)
            eqs, cost = [], 0
            for j in range(1, d + 1):
                tj = ctx.tau(k, tau_c[j])
                eqs.append((h * ctx.dynamics(X[j], U[j - 1], tj) - XP[:, j - 1]) / sc)
                cost = cost + B[j] * ctx.running_cost(X[j], U[j - 1], tj)
                if self.path_at_collocation_points:
                    ctx.path(X[j], U[j - 1], tj)
            ctx.add_cost(h * cost)
            ctx.b.constraint(ca.vertcat(*eqs), 0, 0, "colloc", t_k)
            ctx.node(x, u)
            ctx.fine(t_k, x, u)
            for j in range(1, d + 1):
                if tau_c[j] < 1.0:
                    ctx.fine(ctx.tau(k, tau_c[j]), X[j], U[j - 1])
            x_end = ca.mtimes(Xm, Dm)
            x = ctx.state(ctx.tau(k + 1, 0.0), defer=True)
            ctx.gap(x, x_end, ctx.tau(k + 1, 0.0))
        u_end = sum(m * Uj for m, Uj in zip(end, U, strict=True)) if self.at_points else u
        ctx.terminal_stage(x, u_end)

    @property
    def control_degree(self) -> int:
        return self.degree - 1 if self.at_points else 0

    def interval_controls(self, ctx: Context, s) -> ca.SX:
        """Held: the base's; at points: on each interval the Lagrange polynomial through
        its control values, at the local time s."""
        if not self.at_points:
            return super().interval_controls(ctx, s)
        m = ca.vertcat(*lagrange_basis(self._coef[0][1:], s))
        return ca.horzcat(*[ca.mtimes(U, m) for U in ctx.coefficients])
