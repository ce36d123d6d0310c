"""Where a NaN or inf comes from: the NLP's functions evaluated at a point, in time order.

Ipopt's 'Invalid_Number_Detected' says only that some value was not finite. 'diagnose'
walks the backend's dense trajectory (t_i, x_i, u_i) forward and names the first offender:

1. a state that is not finite: the integration from the last finite point blew up; the
   dynamics entry of largest magnitude there is named, with the state and control;
2. else the first entry of the dynamics f, the running cost L, the stage cost l or the
   path constraints h that is not finite at a point, then the terminal cost E and the
   endpoint conditions e at the end;
3. else the first NLP constraint row (by its slot: kind and time) or the objective, and
   then the first non-finite derivative (a row of the constraint Jacobian or the gradient,
   as sqrt(0) gives).

'explain' applies it where 'solve' needs it: to a start point that is not finite-valued,
and to a solve that ended on invalid numbers or an evaluation error.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .nlp import NLP


def diagnose(nlp: NLP, w: np.ndarray, p: np.ndarray) -> str | None:
    """A sentence naming the first non-finite value at the point (w, p), or None."""
    pr = nlp.prob
    pv = p[nlp.param_slices["p"]]
    t, X, U = (np.array(v) for v in nlp.fine(w, p))
    t, X, U = t.ravel(), X.T, U.T
    nodes = np.array(nlp.trajectory(w, p)[0]).ravel()
    R = pr.reference_samples(np.nan_to_num(t)) if pr.nr else np.zeros((t.size, 0))
    where = _Where(pr, nodes)
    for i in range(t.size):
        if not np.all(np.isfinite(X[i])):
            if i == 0:
                return f"the initial state is not finite: x = {_fmt(X[0])}"
            f = np.array(pr.f(X[i - 1], U[i - 1], pv, t[i - 1], R[i - 1])).ravel()
            bad = np.flatnonzero(~np.isfinite(f))
            j = int(bad[0]) if bad.size else int(np.argmax(np.abs(f)))
            size = "" if bad.size else ", the largest in magnitude,"
            return (
                f"the state becomes {_kind(X[i])} between t = {t[i - 1]:.6g} and {t[i]:.6g}: "
                f"dynamics entry {j} ({where.state(j)}'){size} is {f[j]:.3g} at "
                f"{where.at(i - 1, t, X, U)}"
            )
        args = (X[i], U[i], pv, t[i], R[i])
        for name, fn in (("dynamics", pr.f), ("running cost", pr.L), ("stage cost", pr.l)):
            msg = _first(fn, args, name, where, i, t, X, U)
            if msg:
                return msg
        if pr.h.numel_out(0) and np.all(np.isfinite(U[i])):
            msg = _first(pr.h, args, "path constraint", where, i, t, X, U)
            if msg:
                return msg
    T = float(nodes[-1] - nodes[0])
    for name, fn, args in (
        ("terminal cost", pr.E, (X[-1], pv, T, R[-1])),
        ("endpoint condition", pr.e, (X[-1], pv, T)),
    ):
        if fn.numel_out(0):
            v = np.array(fn(*args)).ravel()
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size:
                return f"{name} entry {int(bad[0])} is {v[bad[0]]:g} at x(T) = {_fmt(X[-1])}"
    return _nlp_level(nlp, w, p)


def explain(sol, w0: np.ndarray) -> None:
    """Set 'sol.diagnosis' to the diagnosis where it applies: a start point w0 at which the
    NLP is not finite, or a solve that ended on invalid numbers or an evaluation error. A
    successful solve needs none (no solver converges from a start where the NLP is not
    finite), so it costs nothing there."""
    if sol.success:
        return
    nlp, p = sol.nlp, sol.p
    w0 = np.clip(w0, nlp.lbw, nlp.ubw)
    start = diagnose_start(nlp, w0, p)
    if start:
        sol.diagnosis = f"at the start point, {start}"
        return
    failed = sol.outcome in ("invalid_number", "error")
    if failed:
        w = sol.result.w if np.all(np.isfinite(sol.result.w)) else w0
        msg = diagnose(nlp, w, p)
        if msg:
            sol.diagnosis = f"at the last iterate, {msg}"
        elif sol.outcome == "invalid_number":
            sol.diagnosis = (
                "the functions and their first derivatives are finite at the last iterate: "
                "the invalid number came from a trial step or the Hessian"
            )


def diagnose_start(nlp: NLP, w0: np.ndarray, p: np.ndarray) -> str | None:
    """The diagnosis at w0 if the objective or a constraint is not finite there."""
    f, g = _values(nlp)(w0, p)
    if np.isfinite(float(f)) and np.all(np.isfinite(np.array(g))):
        return None
    return diagnose(nlp, w0, p) or "the objective or a constraint is not finite"


def _values(nlp: NLP) -> ca.Function:
    """f(w, p) and g(w, p) as one Function, built once per NLP."""
    fn = nlp.__dict__.get("_diagnose_values")
    if fn is None:
        fn = nlp.__dict__["_diagnose_values"] = ca.Function("fg", [nlp.w, nlp.p], [nlp.f, nlp.g])
    return fn


def _nlp_level(nlp: NLP, w: np.ndarray, p: np.ndarray) -> str | None:
    """The first non-finite objective, constraint row or first derivative."""
    f, g = (np.array(v).ravel() for v in _values(nlp)(w, p))
    if not np.isfinite(f[0]):
        return f"the objective is {f[0]:g}"
    slot = _slot(nlp, np.flatnonzero(~np.isfinite(g)))
    if slot:
        return f"constraint {slot} is not finite"
    d = ca.Function("d", [nlp.w, nlp.p], [ca.jacobian(nlp.g, nlp.w), ca.gradient(nlp.f, nlp.w)])
    J, gf = (np.array(v) for v in d(w, p))
    if not np.all(np.isfinite(gf)):
        return f"the gradient of the objective is not finite in variable {_first_index(gf)}"
    rows = np.flatnonzero(~np.all(np.isfinite(J), axis=1))
    slot = _slot(nlp, rows)
    return f"the derivative of constraint {slot} is not finite" if slot else None


def _slot(nlp: NLP, rows: np.ndarray) -> str | None:
    if not rows.size:
        return None
    r = int(rows[0])
    s = next(s for s in nlp.g_slots if r in s.index)
    return f"'{s.kind}' row {r - int(s.index[0])} at tau = {s.tau:.6g}"


def _first_index(a: np.ndarray) -> int:
    return int(np.flatnonzero(~np.isfinite(np.ravel(a)))[0])


def _first(fn: ca.Function, args, name: str, where, i: int, t, X, U) -> str | None:
    v = np.array(fn(*args)).ravel()
    bad = np.flatnonzero(~np.isfinite(v))
    if not bad.size:
        return None
    j = int(bad[0])
    if name == "dynamics":
        entry = f"{name} entry {j} ({where.state(j)}')"
    else:
        entry = name if v.size == 1 and name != "path constraint" else f"{name} {j}"
    return f"{entry} is {v[j]:g} at {where.at(i, t, X, U)}"


class _Where:
    """Names of states and the node of a time, for the messages."""

    def __init__(self, pr, nodes: np.ndarray) -> None:
        self.pr, self.nodes = pr, nodes

    def state(self, j: int) -> str:
        names = self.pr.state_names
        return names[j] if j < len(names) else f"x[{j}]"

    def at(self, i: int, t, X, U) -> str:
        k = int(np.clip(np.searchsorted(self.nodes, t[i] + 1e-12, side="right") - 1, 0, None))
        k = min(k, self.nodes.size - 1)
        return f"node {k} (t = {t[i]:.6g}), where x = {_fmt(X[i])}, u = {_fmt(U[i])}"


def _kind(x: np.ndarray) -> str:
    return "NaN" if np.isnan(x).any() else "inf"


def _fmt(v: np.ndarray) -> str:
    return np.array2string(np.asarray(v), precision=4, separator=", ")
