"""The sampled-data model of an ODE: one held control over a step of any length.

For x' = f(x, u, p, t) with u held over [t, t + h], the step x(t + h) = F(x, u, p, t, h) is
taken by 'substeps' steps of h / substeps of an explicit Runge-Kutta rule (the tableaus of
'nmpc.transcription.integrators', RK4 by default), so a predictor, a filter and the shooting
transcriptions integrate the same model the same way.
"""

from __future__ import annotations

import casadi as ca

from nmpc.transcription.integrators import as_integrator


def sampled_model(f: ca.Function, substeps: int = 4, method: str = "rk4") -> ca.Function:
    """F(x, u, p, t, h) = x(t + h) for x' = f(x, u, p, t), u held; 'f' has exactly these
    four inputs (any sizes) and returns x'."""
    if f.n_in() != 4:
        raise ValueError(f"f must have the inputs (x, u, p, t), got {f.n_in()} inputs")
    rk = as_integrator(method, substeps)
    x, u, p = (ca.SX.sym(n, f.size1_in(i)) for i, n in enumerate("xup"))
    t, h = ca.SX.sym("t"), ca.SX.sym("h")

    def rhs(xs: ca.SX, s: float) -> tuple[ca.SX, ca.SX]:
        return f(xs, u, p, t + s * h), ca.SX(0)

    xn, _, _ = rk.step(rhs, x, h)
    return ca.Function("F", [x, u, p, t, h], [xn], ["x", "u", "p", "t", "h"], ["xf"])


def model_dynamics(prob) -> ca.Function:
    """f(x, u, p, t) of a compiled OCP, with its references at zero (as plants see them)."""
    x, u, p = ca.SX.sym("x", prob.nx), ca.SX.sym("u", prob.nu), ca.SX.sym("p", prob.np_)
    t = ca.SX.sym("t")
    return ca.Function("f", [x, u, p, t], [prob.f(x, u, p, t, ca.DM.zeros(prob.nr))])
