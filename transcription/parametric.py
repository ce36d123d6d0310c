"""Parametric controls integrated by Runge-Kutta: the lecture's MPC transcription.

The control is a finite-dimensional family u(t; alpha): on each of k segments a polynomial
of order n in a well-conditioned basis of the local time sigma in [0, 1],

    u(sigma) = sum_{i=0..n} alpha_{j,i} b_i(sigma),
    Bernstein  b_i = binom(n, i) sigma^i (1 - sigma)^(n - i)   (bounds on alpha bound u),
    Chebyshev  b_i = T_i(2 sigma - 1)                           (bounds imposed pointwise),

and the trajectory x(t; alpha) comes from integrating x' = f(x, u(t; alpha), p, t) from x0
over the N intervals of the grid (single shooting). Order 0 is piecewise constant.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import comb

import casadi as ca
import numpy as np
import scipy.sparse as sp

from nmpc.ocp.validate import integer, optional

from .base import Context, Transcription, register
from .integrators import RungeKutta, as_integrator


def basis_values(sigma, order: int, basis: str):
    """[b_0(sigma), ..., b_n(sigma)] for a number, array or SX sigma."""
    if basis == "bernstein":
        return [comb(order, i) * sigma**i * (1 - sigma) ** (order - i) for i in range(order + 1)]
    x = 2 * sigma - 1
    T = [1 + 0 * x, x]
    for _ in range(2, order + 1):
        T.append(2 * x * T[-1] - T[-2])
    return T[: order + 1]


def default_segments(N: int) -> int:
    """N / m for m the largest divisor of N not above 5: segments of about five intervals."""
    return N // max(m for m in range(1, 6) if N % m == 0)


@register("polynomial")
class PolynomialControl(Transcription):
    """Controls as polynomials of ``order`` on ``segments`` pieces, states by RK integration.

    ``N`` is the number of integration intervals and must be a multiple of ``segments``;
    by default each segment spans the largest divisor of N not above 5 intervals (10
    segments at N = 50). ``shooting='multiple'`` adds the states at the segment starts as
    variables with gap constraints (better conditioned for unstable systems and long
    horizons). Single shooting builds an MX NLP (one call of the interval's SX function per
    interval, see 'symbols').

    Why the default follows N: one cubic over the whole horizon (the former default,
    segments=1) has 4 coefficients for the 4 endpoint conditions of the cart-pole swing-up
    (P1), and no cubic reaches them at all: Ipopt reports the problem infeasible for either
    basis, from random starting coefficients and with force limits up to 1000 N, so neither
    the conditioning of the basis, the initial coefficients nor the integration (RK4 at
    N = 50, accurate to 5e-3) is the cause; the family is too small.
    """

    def __init__(
        self,
        N: int = 50,
        grid: Sequence[float] | None = None,
        order: int = 3,
        segments: int | None = None,
        basis: str = "bernstein",
        integrator: RungeKutta | str = "rk4",
        substeps: int = 1,
        shooting: str = "single",
    ) -> None:
        super().__init__(N, grid)
        if shooting not in ("single", "multiple"):
            raise ValueError(f"shooting must be 'single' or 'multiple', got {shooting!r}")
        self.shooting = shooting
        if basis not in ("bernstein", "chebyshev"):
            raise ValueError(f"basis must be 'bernstein' or 'chebyshev', got {basis!r}")
        order = integer(order, "polynomial order", minimum=0)
        segments = optional(integer, segments, "segments", minimum=1)
        if segments is not None and self.N % segments:
            raise ValueError(
                f"N = {self.N} integration intervals must be a multiple of segments = {segments}"
            )
        self.order = int(order)
        self.segments = segments
        self._nseg = int(segments) if segments is not None else default_segments(self.N)
        self.basis = basis
        self.integrator = integrator
        self.substeps = substeps
        self._rk = as_integrator(integrator, substeps)

    @property
    def symbols(self) -> type:
        """MX for single shooting (a chain of interval calls), SX for multiple shooting."""
        return ca.MX if self.shooting == "single" else ca.SX

    @property
    def _per_segment(self) -> int:
        return self.N // self._nseg

    def _segment_bounds(self, j: int) -> tuple[float, float]:
        m = self._per_segment
        return float(self.grid[j * m]), float(self.grid[(j + 1) * m])

    def _u(self, A: ca.SX, sigma) -> ca.SX:
        b = basis_values(sigma, self.order, self.basis)
        return sum(A[:, i] * b[i] for i in range(self.order + 1))

    def build(self, ctx: Context) -> None:
        pr = ctx.prob
        n1 = self.order + 1
        x = ctx.x0
        ctx.coefficients = []
        bernstein = self.basis == "bernstein"
        lb = pr.u_lb if bernstein else -np.inf
        ub = pr.u_ub if bernstein else np.inf
        guess = np.zeros((n1, pr.nu))
        guess[:] = pr.u_guess if bernstein else 0.0
        if not bernstein:
            guess[0] = pr.u_guess
        multiple = self.shooting == "multiple"
        chain = self._rk.chain(ctx)
        for j in range(self._nseg):
            ctx.stage()
            if j == 0 and multiple:
                x = ctx.state(0.0, free=ctx.x0_given)
                ctx.initial_condition(x)
            elif j == 0 and pr.x0 is None and not pr.x0_parametric:
                x = ctx.state(0.0)
            a, b = self._segment_bounds(j)
            scale = np.tile(pr.u_scale, n1)
            alpha = ctx.b.variable(
                "alpha",
                n1 * pr.nu,
                np.tile(lb, n1) if bernstein else lb,
                np.tile(ub, n1) if bernstein else ub,
                scale,
                "coef",
                a,
                guess.ravel(),
            )
            A = ca.reshape(alpha, pr.nu, n1)
            ctx.coefficients.append(A)
            for k in range(j * self._per_segment, (j + 1) * self._per_segment):
                tk = ctx.tau(k, 0.0)

                def u_at(s: float, k=k, A=A, a=a, b=b) -> ca.SX:
                    return self._u(A, (ctx.tau(k, s) - a) / (b - a))

                if k and not (multiple and k == j * self._per_segment):
                    ctx.state_bounds(x, tk)
                ctx.path(x, u_at(0.0), tk, first=k == 0)
                if not bernstein:
                    for s in self._rk.fractions():
                        ctx.b.constraint(u_at(s), pr.u_lb, pr.u_ub, "ub", ctx.tau(k, s))
                sig = [(ctx.tau(k, float(s)) - a) / (b - a) for s in chain.fractions]
                B = np.array(basis_values(np.array(sig), self.order, self.basis))
                x_next, q, subs = chain.across(k, x, A, B.reshape(n1, -1))
                ctx.add_cost(q)
                ctx.node(x, u_at(0.0))
                ctx.fine(tk, x, u_at(0.0))
                for s, xs in subs[:-1]:
                    ctx.fine(ctx.tau(k, s), xs, u_at(s))
                x = x_next
            if multiple:
                x_end = x
                x = ctx.state(b, defer=True)
                ctx.gap(x, x_end, b)
        ctx.terminal_stage(x, u_at(1.0))
        if not multiple:
            ctx.state_bounds(x, 1.0)

    @property
    def control_degree(self) -> int:
        return self.order

    def interval_controls(self, ctx: Context, s) -> ca.SX:
        """On interval k of segment j, the segment's polynomial at its local time."""
        out = []
        for k in range(self.N):
            j = k // self._per_segment
            a, b = self._segment_bounds(j)
            tau = float(self.grid[k]) + s * float(self.grid[k + 1] - self.grid[k])
            out.append(self._u(ctx.coefficients[j], (tau - a) / (b - a)))
        return ca.horzcat(*out)

    def coefficient_shift(self, ctx: Context) -> sp.csr_matrix:
        """alpha' fitted (least squares on 2(n+1) points per segment) so that
        u(tau; alpha') = u(tau + dtau; alpha), holding u beyond the horizon end."""
        n1, nseg = self.order + 1, self._nseg
        dtau = float(self.grid[1] - self.grid[0])
        sig = 0.5 - 0.5 * np.cos(np.pi * (np.arange(2 * n1) + 0.5) / (2 * n1))
        fit = np.linalg.pinv(np.array(basis_values(sig, self.order, self.basis)).T)
        M = np.zeros((nseg * n1, nseg * n1))
        for j in range(nseg):
            a, b = self._segment_bounds(j)
            target = np.minimum(a + sig * (b - a) + dtau, 1.0)
            E = np.zeros((sig.size, nseg * n1))
            for i, t in enumerate(target):
                jj = min(int(np.searchsorted(self._breaks, t, side="right")) - 1, nseg - 1)
                aa, bb = self._segment_bounds(jj)
                sigma = (t - aa) / (bb - aa)
                E[i, jj * n1 : (jj + 1) * n1] = basis_values(sigma, self.order, self.basis)
            M[j * n1 : (j + 1) * n1] = fit @ E
        idx = np.concatenate([s.index for s in ctx.b.w_slots if s.kind == "coef"])
        full = sp.kron(sp.csr_matrix(M), sp.identity(ctx.prob.nu)).tocoo()
        nw = ctx.b.nw
        return sp.csr_matrix((full.data, (idx[full.row], idx[full.col])), shape=(nw, nw))

    def fit_coefficients(self, u_of_tau) -> np.ndarray:
        """Coefficients (segments, order + 1, nu) whose polynomials fit u(tau) = u_of_tau(tau)
        (vectorised, (len(tau), nu)) by least squares on 2 (n + 1) points per segment."""
        n1 = self.order + 1
        sig = 0.5 - 0.5 * np.cos(np.pi * (np.arange(2 * n1) + 0.5) / (2 * n1))
        fit = np.linalg.pinv(np.array(basis_values(sig, self.order, self.basis)).T)
        out = []
        for j in range(self._nseg):
            a, b = self._segment_bounds(j)
            out.append(fit @ u_of_tau(a + sig * (b - a)))
        return np.array(out)

    @property
    def _breaks(self) -> np.ndarray:
        return np.array([self._segment_bounds(j)[0] for j in range(self._nseg)] + [1.0])


@register("piecewise_constant")
class PiecewiseConstant(PolynomialControl):
    """Controls constant on each of ``segments`` pieces (k segments), states by RK; the
    default segments follow N as for 'polynomial' (10 at N = 50)."""

    def __init__(
        self,
        N: int = 50,
        grid: Sequence[float] | None = None,
        segments: int | None = None,
        integrator: RungeKutta | str = "rk4",
        substeps: int = 1,
    ) -> None:
        super().__init__(N, grid, 0, segments, "bernstein", integrator, substeps)
