"""Validation of an ``OCP`` and its translation into CasADi functions."""

from __future__ import annotations

import casadi as ca
import numpy as np

from . import validate
from .problem import OCP, CompiledOCP, FreeTime


def _function(name: str, args: list[ca.SX], arg_names: list[str], expr: ca.SX) -> ca.Function:
    """Build ``name(args) -> expr``, naming undeclared symbols instead of a CasADi trace."""
    declared = {s.name() for a in args for s in ca.symvar(a)}
    free = [s.name() for s in ca.symvar(expr) if s.name() not in declared]
    if free:
        raise ValueError(
            f"{name} uses symbols that the OCP did not declare (or may not use there): {free}; "
            f"{name} may depend on {arg_names}"
        )
    return ca.Function(name, args, [expr], arg_names, ["out"])


def compile_ocp(ocp: OCP) -> CompiledOCP:
    """Check the declaration is complete and consistent; return its functions.

    Raises ``ValueError`` naming the problem: no states, no dynamics, shapes, free symbols,
    a missing horizon, an initial state outside the state bounds.
    """
    if not ocp.states:
        raise ValueError(f"OCP {ocp.name!r} declares no states: use ocp.state(...)")
    validate.real(ocp.t0, "ocp.t0")
    if ocp.f is None:
        raise ValueError(f"OCP {ocp.name!r} has no dynamics: call ocp.dynamics(f)")
    if ocp.f.numel() != ocp.nx:
        raise ValueError(
            f"dynamics have {ocp.f.numel()} entries but the OCP declares {ocp.nx} states"
        )
    if ocp.time is None:
        raise ValueError(
            f"OCP {ocp.name!r} has no horizon: call ocp.horizon(T) or ocp.free_time(lb, ub)"
        )
    x, u, p, t, r, T = ocp.x, ocp.u, ocp.p, ocp.t, ocp.r, ocp.T
    stage_args, stage_names = [x, u, p, t, r], ["x", "u", "p", "t", "r"]
    f = _function("dynamics", stage_args[:4] + [r], stage_names, ca.vec(ocp.f))
    L = _function("running_cost", stage_args, stage_names, ocp.L)
    stage_cost = _function("stage_cost", stage_args, stage_names, ocp.l)
    E = _function("terminal_cost", [x, p, T, r], ["x", "p", "T", "r"], ocp.E)
    path = ocp.path
    h = _function(
        "path_constraints",
        stage_args,
        stage_names,
        ca.vertcat(*[c.expr for c in path]) if path else ca.SX(0, 1),
    )
    stack = np.concatenate

    def rows(cs, attr):
        if not cs:
            return np.zeros(0)
        return stack([np.broadcast_to(getattr(c, attr), c.expr.shape[0]) for c in cs])

    e = _function(
        "final_constraints",
        [x, p, T],
        ["x", "p", "T"],
        ca.vertcat(*[c.expr for c in ocp.final]) if ocp.final else ca.SX(0, 1),
    )
    x_lb, x_ub = OCP._stack(ocp.states, "lb"), OCP._stack(ocp.states, "ub")
    if ocp.x0 is not None:
        out = np.flatnonzero((ocp.x0 < x_lb) | (ocp.x0 > x_ub))
        if out.size:
            i = int(out[0])
            raise ValueError(
                f"infeasible bounds: initial state x[{i}] = {ocp.x0[i]} outside "
                f"[{x_lb[i]}, {x_ub[i]}]"
            )
    if isinstance(ocp.time, FreeTime) and ocp.signals:
        raise ValueError(
            "time-varying reference signals need a fixed horizon (their sample times would "
            "depend on the free final time); write the reference as an expression of ocp.t"
        )
    u_lb, u_ub = OCP._stack(ocp.controls, "lb"), OCP._stack(ocp.controls, "ub")
    u_guess = (
        np.concatenate([v.guess if v.guess is not None else np.zeros(v.size) for v in ocp.controls])
        if ocp.controls
        else np.zeros(0)
    )
    x_guess = None
    if any(v.guess is not None for v in ocp.states):
        x_guess = _state_guess(ocp.states, ocp.t0)
    ms = ocp.measurements
    y = _function(
        "measurements",
        [x, p],
        ["x", "p"],
        ca.vertcat(*[m.expr for m in ms]) if ms else ca.SX(0, 1),
    )
    return CompiledOCP(
        name=ocp.name,
        nx=ocp.nx,
        nu=ocp.nu,
        np_=p.shape[0],
        nr=r.shape[0],
        f=f,
        L=L,
        l=stage_cost,
        E=E,
        h=h,
        h_lb=rows(path, "lb"),
        h_ub=rows(path, "ub"),
        h_soft=rows(path, "soft").astype(bool),
        h_weight=rows(path, "weight").astype(float),
        e=e,
        e_lb=rows(ocp.final, "lb"),
        e_ub=rows(ocp.final, "ub"),
        x_lb=x_lb,
        x_ub=x_ub,
        u_lb=u_lb,
        u_ub=u_ub,
        x_scale=OCP._stack(ocp.states, "scale"),
        u_scale=OCP._stack(ocp.controls, "scale"),
        x_guess=x_guess,
        u_guess=np.clip(u_guess, u_lb, u_ub),
        x0=ocp.x0,
        x0_parametric=ocp.x0_parametric,
        x_final=_final_state_value(ocp),
        t0=ocp.t0,
        time=ocp.time,
        parameter_values=dict(ocp.parameter_values),
        parameter_names=[(v.name, v.size) for v in ocp.parameters],
        signals=[ocp.signals[v.name] for v in ocp.references],
        state_names=_element_names(ocp.states),
        control_names=_element_names(ocp.controls),
        y=y,
        y_std=stack([m.std for m in ms]) if ms else np.zeros(0),
        measurement_names=[(m.name, m.size) for m in ms],
        state_variables=[(v.name, v.size) for v in ocp.states],
        control_variables=[(v.name, v.size) for v in ocp.controls],
        objective_sign=ocp.objective_sign,
    )


def _state_guess(states, t0: float):
    """x_guess(tau, T) stacked from each state's constant guess or its function of time
    t = t0 + tau T or of tau (as declared by 'guess_in')."""

    def one(v, tau: float, T: float) -> np.ndarray:
        if v.guess is None:
            return np.zeros(v.size)
        if callable(v.guess):
            g = v.guess(tau if v.guess_in == "tau" else t0 + tau * T)
        else:
            g = v.guess
        out = np.asarray(g, dtype=float).ravel()
        if out.size != v.size or not np.all(np.isfinite(out)):
            raise ValueError(f"guess of state {v.name!r} must give {v.size} finite values")
        return out

    return lambda tau, T: np.concatenate([one(v, tau, T) for v in states])


def _element_names(vs) -> list[str]:
    names = []
    for v in vs:
        if v.labels:
            names.extend(v.labels)
        else:
            names.extend([v.name] if v.size == 1 else [f"{v.name}[{i}]" for i in range(v.size)])
    return names


def _final_state_value(ocp: OCP) -> np.ndarray | None:
    """The final state components that the endpoint conditions pin (for guesses): a row
    a x_i + c = b with lb = ub, constant a != 0 and c, pins x_i = (b - c) / a. NaN marks
    the free components; None if none is pinned."""
    if not ocp.final:
        return None
    e = ca.vertcat(*[c.expr for c in ocp.final])
    lb = np.concatenate([c.lb for c in ocp.final])
    ub = np.concatenate([c.ub for c in ocp.final])
    x, others = ocp.x, ca.vertcat(ocp.p, ocp.T)
    J = ca.jacobian(e, x)
    c = ca.substitute(e, x, ca.DM.zeros(ocp.nx))
    out = np.full(ocp.nx, np.nan)
    for i in range(e.shape[0]):
        row = ca.densify(J[i, :])
        if lb[i] != ub[i] or ca.depends_on(row, ca.vertcat(x, others)):
            continue
        if ca.depends_on(c[i], others):
            continue
        a = np.array(ca.evalf(row)).ravel()
        nz = np.flatnonzero(a)
        if nz.size == 1:
            out[nz[0]] = (lb[i] - float(ca.evalf(c[i]))) / a[nz[0]]
    return None if np.isnan(out).all() else out
