"""Recovery from a measured state that violates a hard state constraint.

A disturbance can push the state beyond a hard state bound or state path constraint, where
no control brings it back within one interval: the OCP is then infeasible and stays so for
several steps. 'soften' states the soft twin of the OCP: every state bound and every hard
path constraint that involves the state becomes soft, with slacks s >= 0,

    lb - s <= c(x, u) <= ub + s,   and the exact L1 penalty  w s  in the cost,

(state bounds as the rows c = x_i / x_scale_i). For a weight w larger than the constraints'
multipliers the twin has the same solutions as the OCP wherever the OCP is feasible; where it
is not, it returns the state to its constraints as fast as the controls allow. Constraints
on the controls alone and the endpoint conditions stay hard.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from nmpc.ocp.problem import CompiledOCP
from nmpc.transcription.nlp import NLP

#: a measured state violates a constraint when it is beyond it by more than this (in the
#: constraint's units; state bounds in units of the state's scale)
VIOLATION_TOL = 1e-6


def state_rows(prob: CompiledOCP) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the path-constraint rows that involve the state and of those that involve
    the control."""
    h = prob.h
    if h.numel_out(0) == 0:
        return np.zeros(0, dtype=bool), np.zeros(0, dtype=bool)
    sx = h.sx_in()
    out = h(*sx)
    rows = range(out.shape[0])
    on_x = np.array([ca.depends_on(out[i], sx[0]) for i in rows], dtype=bool)
    on_u = np.array([ca.depends_on(out[i], sx[1]) for i in rows], dtype=bool)
    return on_x, on_u


def has_state_constraints(prob: CompiledOCP) -> bool:
    """Whether the OCP has a finite state bound or a hard path constraint on the state."""
    on_x, _ = state_rows(prob)
    bounded = np.isfinite(prob.x_lb) | np.isfinite(prob.x_ub)
    return bool(bounded.any() or np.any(on_x & ~prob.h_soft))


def soften(prob: CompiledOCP, weight: float) -> CompiledOCP:
    """The soft twin of 'prob': its state bounds and the hard path constraints that involve
    the state as soft path constraints with the exact L1 penalty 'weight' per unit of
    violation (state bounds per unit of the state's scale)."""
    if not (np.isfinite(weight) and weight > 0):
        raise ValueError(f"recovery_weight must be positive and finite, got {weight!r}")
    x, u, p, t, r = prob.h.sx_in()
    on_x, _ = state_rows(prob)
    bounded = np.flatnonzero(np.isfinite(prob.x_lb) | np.isfinite(prob.x_ub))
    scale = prob.x_scale[bounded]
    rows = ca.vertcat(prob.h(x, u, p, t, r), x[bounded.tolist()] / ca.DM(scale))
    h = ca.Function("path_constraints", [x, u, p, t, r], [rows], prob.h.name_in(), ["out"])
    softened = on_x & ~prob.h_soft
    n = bounded.size
    return dataclasses.replace(
        prob,
        h=h,
        h_lb=np.concatenate([prob.h_lb, prob.x_lb[bounded] / scale]),
        h_ub=np.concatenate([prob.h_ub, prob.x_ub[bounded] / scale]),
        h_soft=np.concatenate([prob.h_soft | softened, np.ones(n, dtype=bool)]),
        h_weight=np.concatenate(
            [np.where(softened, float(weight), prob.h_weight), np.full(n, float(weight))]
        ),
        x_lb=np.full(prob.nx, -np.inf),
        x_ub=np.full(prob.nx, np.inf),
    )


class StateCheck:
    """The largest violation of the hard state constraints at a measured state x: the state
    bounds (in units of the state's scale) and the hard path constraints that involve the
    state and not the control, evaluated at (x, p, t, r(t)); 0 when x satisfies them."""

    def __init__(self, prob: CompiledOCP) -> None:
        on_x, on_u = state_rows(prob)
        self.rows = np.flatnonzero(on_x & ~on_u & ~prob.h_soft)
        self.prob = prob
        self.lb, self.ub = prob.h_lb[self.rows], prob.h_ub[self.rows]

    def __call__(self, x: np.ndarray, p: np.ndarray, t: float) -> float:
        pr = self.prob
        sc = pr.x_scale
        worst = max(0.0, float(np.max((pr.x_lb - x) / sc, initial=0.0)))
        worst = max(worst, float(np.max((x - pr.x_ub) / sc, initial=0.0)))
        if self.rows.size:
            r = pr.reference_samples(np.array([t]))[0] if pr.nr else np.zeros(0)
            h = np.array(pr.h(x, pr.u_guess, p, t, r)).ravel()[self.rows]
            worst = max(worst, float(np.max(self.lb - h)), float(np.max(h - self.ub)))
        return worst


def slot_map(a: NLP, b: NLP) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) with w_b[ib] = w_a[ia] for the variables two transcriptions of one
    OCP share: every block but the slacks, matched in order by kind, time and size."""
    sa = [s for s in a.w_slots if s.kind != "slack"]
    sb = [s for s in b.w_slots if s.kind != "slack"]
    same = len(sa) == len(sb) and all(
        x.kind == y.kind and x.tau == y.tau and x.index.size == y.index.size
        for x, y in zip(sa, sb, strict=False)
    )
    if not same:
        raise RuntimeError("the soft twin's variables do not match the problem's")
    cat = lambda slots: np.concatenate([s.index for s in slots]).astype(int)  # noqa: E731
    return (cat(sa), cat(sb)) if sa else (np.zeros(0, int), np.zeros(0, int))
