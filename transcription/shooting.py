"""Single and multiple shooting with a shared Runge-Kutta integrator.

Both hold the control constant on each interval, u(t) = u_k on [t_k, t_k+1), and integrate
x' = f(x, u_k, p, t) with q' = L by the integrator:
  single shooting  x_{k+1} = F(x_k, u_k) substituted, only u (and T) are variables;
  multiple shooting x_k are variables too, with the gap constraints x_{k+1} - F(x_k, u_k) = 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from .base import Context, Transcription, register
from .integrators import RungeKutta, as_integrator


class _Shooting(Transcription):
    def __init__(
        self,
        N: int = 50,
        grid: Sequence[float] | None = None,
        integrator: RungeKutta | str = "rk4",
        substeps: int = 1,
    ) -> None:
        super().__init__(N, grid)
        self.integrator = integrator
        self.substeps = substeps
        self._rk = as_integrator(integrator, substeps)

    def _interval(self, ctx: Context, chain, k: int, xk, uk):
        """Integrate interval k; record its node and fine points; add its cost."""
        x_next, q, subs = chain.across(k, xk, uk, np.ones((1, chain.fractions.size)))
        ctx.add_cost(q)
        ctx.node(xk, uk)
        ctx.fine(ctx.tau(k, 0.0), xk, uk)
        for s, xs in subs[:-1]:
            ctx.fine(ctx.tau(k, s), xs, uk)
        return x_next


@register("single_shooting")
class SingleShooting(_Shooting):
    """Controls as variables, states by integration from x0 (state bounds as constraints).

    The NLP is MX: one call of the interval's SX function per interval (see 'symbols').
    """

    symbols = ca.MX

    def build(self, ctx: Context) -> None:
        chain = self._rk.chain(ctx)
        ctx.stage()
        x = ctx.x0
        if ctx.prob.x0 is None and not ctx.prob.x0_parametric:
            x = ctx.state(0.0)
        for k in range(ctx.N):
            if k:
                ctx.stage()
                ctx.state_bounds(x, ctx.tau(k, 0.0))
            u = ctx.control(ctx.tau(k, 0.0))
            ctx.path(x, u, ctx.tau(k, 0.0), first=k == 0)
            x = self._interval(ctx, chain, k, x, u)
        ctx.terminal_stage(x, u)
        ctx.state_bounds(x, 1.0)


@register("multiple_shooting")
class MultipleShooting(_Shooting):
    """States and controls at the nodes, with gap constraints between intervals."""

    def build(self, ctx: Context) -> None:
        chain = self._rk.chain(ctx)
        x = ctx.initial_node()
        for k in range(ctx.N):
            u = ctx.interval_control(k, x)
            x_end = self._interval(ctx, chain, k, x, u)
            x = ctx.state(ctx.tau(k + 1, 0.0), defer=True)
            ctx.gap(x, x_end, ctx.tau(k + 1, 0.0))
        ctx.terminal_stage(x, u)
