"""The NLP a transcription builds, ordered stage by stage.

    minimise f(w, p)  subject to  lbw <= w <= ubw,  lbg <= g(w, p) <= ubg.

Decision variables and constraints are appended stage by stage (stage k holds what lives on
interval k, the last stage the terminal node), so ``stages`` gives each stage's slice of w and
g, as structure-exploiting solvers need. Every block carries a *slot*: what it is (state,
control, slack, coefficient, time) and the normalised horizon time tau in [0, 1] it belongs
to. Slots give the initial guess, the warm-start shift and the map back to trajectories.
The symbols are CasADi SX (expanded scalar graphs, the fastest to evaluate and to
differentiate into sparse Hessians), except for the single-shooting family, whose NLP is MX:
its integration chain is a sequence of calls of one SX function per interval, so the build
grows about linearly in N where an expanded SX chain builds a dense exact Hessian in N^2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sp

from nmpc.ocp.validate import finite_vector, real


@dataclass(frozen=True)
class Slot:
    """A block of w (or g): ``index`` into the vector, ``kind`` and its time ``tau``."""

    kind: str
    index: np.ndarray
    tau: float


@dataclass(frozen=True)
class Stage:
    """Index ranges of one stage in w and in g."""

    w: slice
    g: slice


@dataclass
class NLP:
    """A parametric NLP with its stage structure and maps back to trajectories.

    ``p`` stacks [t0, x0 (if parametric), model parameters, reference samples]; its layout
    is in ``param_slices``; ``reference_taus`` are the normalised times where references are
    sampled. ``trajectory(w, p)`` returns node times, node states (nx x N+1) and controls at
    the interval starts (nu x N); ``fine(w, p)`` the same on the backend's fine grid;
    ``control(w, p, tau)`` the control at any normalised time, ``interval_controls(w, p, s)``
    the control at the local time s of every interval (nu x N), a polynomial of degree
    ``control_degree`` in s. ``w0`` is the default guess
    (states filled in at solve time from x0). ``method`` and ``prob`` are the transcription
    and the compiled OCP it came from. ``hess_lag``, for MX NLPs, is the upper triangle of the
    Hessian of the Lagrangian lam_f f + lam_g' g as the Jacobian of its gradient (nlpsol's
    'hess_lag' option): for the dense Hessian of single shooting this builds several times
    faster than nlpsol's symmetric (star-coloured) default.
    """

    w: ca.SX
    lbw: np.ndarray
    ubw: np.ndarray
    w0: np.ndarray
    f: ca.SX
    g: ca.SX
    lbg: np.ndarray
    ubg: np.ndarray
    p: ca.SX
    param_slices: dict[str, slice]
    reference_taus: np.ndarray
    stages: list[Stage]
    w_slots: list[Slot]
    g_slots: list[Slot]
    x_scale: np.ndarray
    u_scale: np.ndarray
    trajectory: ca.Function
    fine: ca.Function
    control: ca.Function
    interval_controls: ca.Function
    control_degree: int
    method: object
    prob: object
    shift_w: sp.csr_matrix = field(repr=False, default=None)
    shift_g: sp.csr_matrix = field(repr=False, default=None)
    T_index: int | None = None
    T_scale: float = 1.0
    hess_lag: ca.Function | None = field(repr=False, default=None)

    @property
    def state_slots(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices (n_slots, nx) of the state blocks in w and their times tau."""
        if not hasattr(self, "_state_slots"):
            xs = [s for s in self.w_slots if s.kind == "x"]
            idx = np.array([s.index for s in xs], dtype=int).reshape(len(xs), self.x_scale.size)
            self._state_slots = (idx, np.array([s.tau for s in xs]))
        return self._state_slots

    @property
    def nw(self) -> int:
        return self.w.shape[0]

    @property
    def ng(self) -> int:
        return self.g.shape[0]

    def __repr__(self) -> str:
        kinds: dict[str, int] = {}
        for s in self.w_slots:
            kinds[s.kind] = kinds.get(s.kind, 0) + s.index.size
        blocks = ", ".join(f"{n} {k}" for k, n in kinds.items())
        eq = int(np.sum(self.lbg == self.ubg))
        layout = ", ".join(k for k, sl in self.param_slices.items() if sl.stop > sl.start)
        return "\n".join(
            [
                f"NLP of {getattr(self.prob, 'name', '?')!r} by {self.method!r}",
                f"variables    {self.nw} ({blocks})",
                f"constraints  {self.ng} ({eq} equalities, {self.ng - eq} inequalities)",
                f"parameters   {self.p.shape[0]} ({layout})",
                f"stages       {len(self.stages)}",
            ]
        )


class NLPBuilder:
    """Collects variables and constraints stage by stage, as symbols of ``sym`` (ca.SX, or
    ca.MX for the chains of single shooting)."""

    def __init__(self, sym: type = ca.SX) -> None:
        self.sym = sym
        self.w: list[ca.SX] = []
        self.lbw: list[np.ndarray] = []
        self.ubw: list[np.ndarray] = []
        self.w0: list[np.ndarray] = []
        self.g: list[ca.SX] = []
        self.lbg: list[np.ndarray] = []
        self.ubg: list[np.ndarray] = []
        self.w_slots: list[Slot] = []
        self.g_slots: list[Slot] = []
        self.stages: list[Stage] = []
        self.nw = 0
        self.ng = 0
        self._stage_start = (0, 0)
        self._deferred: list[tuple] = []
        self.cost = sym(0)

    def stage(self) -> None:
        """Close the current stage (if any) and open the next one.

        Variables created with ``defer=True`` (the next node's state, which the current
        stage's dynamics constraint already refers to) become the first of the new stage.
        """
        if self.nw > self._stage_start[0] or self.ng > self._stage_start[1]:
            self._close()
        self._stage_start = (self.nw, self.ng)
        for args in self._deferred:
            self._append(*args)
        self._deferred = []

    def _close(self) -> None:
        w0, g0 = self._stage_start
        self.stages.append(Stage(slice(w0, self.nw), slice(g0, self.ng)))

    def variable(
        self,
        name: str,
        n: int,
        lb: np.ndarray,
        ub: np.ndarray,
        scale: np.ndarray,
        kind: str,
        tau: float,
        guess=0.0,
        defer: bool = False,
    ) -> ca.SX:
        """Append ``n`` variables, scaled: the NLP sees w = v / scale; returns v."""
        sym = self.sym.sym(name, n)
        scale = np.broadcast_to(np.asarray(scale, float), n)
        args = (sym, lb, ub, scale, kind, tau, guess)
        if defer:
            self._deferred.append(args)
        else:
            self._append(*args)
        return sym * ca.DM(scale)

    def _append(self, sym, lb, ub, scale, kind, tau, guess) -> None:
        n = sym.shape[0]
        self.w.append(sym)
        self.lbw.append(np.broadcast_to(lb, n) / scale)
        self.ubw.append(np.broadcast_to(ub, n) / scale)
        self.w0.append(np.broadcast_to(guess, n) / scale)
        self.w_slots.append(Slot(kind, np.arange(self.nw, self.nw + n), tau))
        self.nw += n

    def constraint(self, expr: ca.SX, lb, ub, kind: str, tau: float) -> None:
        """Append ``lb <= expr <= ub``."""
        n = expr.shape[0]
        if n == 0:
            return
        self.g.append(expr)
        self.lbg.append(np.broadcast_to(np.asarray(lb, float), n).copy())
        self.ubg.append(np.broadcast_to(np.asarray(ub, float), n).copy())
        self.g_slots.append(Slot(kind, np.arange(self.ng, self.ng + n), tau))
        self.ng += n

    def finish(self) -> tuple:
        """Close the last stage and stack everything."""
        if self._deferred:
            raise RuntimeError("a deferred variable was never placed in a stage")
        self.stage()
        cat = lambda xs: np.concatenate(xs) if xs else np.zeros(0)  # noqa: E731
        return (
            ca.vertcat(*self.w),
            cat(self.lbw),
            cat(self.ubw),
            cat(self.w0),
            ca.vertcat(*self.g) if self.g else self.sym(0, 1),
            cat(self.lbg),
            cat(self.ubg),
        )


def shift_matrix(slots: list[Slot], n: int, dtau: float) -> sp.csr_matrix:
    """The warm-start map v_next = S v: each slot takes the value at tau + dtau.

    Slots of one kind and size are treated as samples of one trajectory in tau; the value at
    tau + dtau is linearly interpolated between them and held beyond the last one. On a
    uniform grid this is the shift by one interval exactly. A kind with a single sample (a
    free final time) maps to itself. The initial condition x_0 - x0 = 0 is the tau = 0 sample
    of the continuity constraints x_k - x(t_k^-) = 0: both multipliers are the co-state of
    the node state, so the next initial condition takes the continuity multiplier at dtau.
    """
    rows, cols, vals = [], [], []
    groups: dict[tuple[str, int], list[Slot]] = {}
    for s in slots:
        groups.setdefault(({"x0": "gap"}.get(s.kind, s.kind), s.index.size), []).append(s)
    for group in groups.values():
        group = sorted(group, key=lambda s: s.tau)
        taus = np.array([s.tau for s in group])
        for s in group:
            target = s.tau + dtau
            j = int(np.searchsorted(taus, target - 1e-12, side="left"))
            if j >= len(group) or len(group) == 1:
                pairs = [(group[-1] if len(group) > 1 else s, 1.0)]
            elif abs(taus[j] - target) < 1e-9 or j == 0:
                pairs = [(group[j], 1.0)]
            else:
                a = (target - taus[j - 1]) / (taus[j] - taus[j - 1])
                pairs = [(group[j - 1], 1.0 - a), (group[j], a)]
            for src, wgt in pairs:
                rows.extend(s.index)
                cols.extend(src.index)
                vals.extend([wgt] * s.index.size)
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def initial_state_argument(pr, x0) -> np.ndarray | None:
    """The x0 given at solve time for the OCP or CompiledOCP 'pr': finite with nx entries
    where the initial state is a parameter, None where it is fixed (a given x0 is then a
    ValueError, as a missing one is for a parametric initial state)."""
    if pr.x0_parametric:
        if x0 is None:
            raise ValueError(f"OCP {pr.name!r} has a parametric initial state: pass x0=...")
        return finite_vector(x0, "x0", pr.nx)
    if x0 is not None:
        raise ValueError(
            f"OCP {pr.name!r} fixes its initial state; call ocp.initial_state() without a value "
            "to make it a parameter set at solve time"
        )
    return None


def nlp_parameters(
    nlp: NLP,
    x0: np.ndarray | None = None,
    params: dict | None = None,
    t0: float | None = None,
) -> np.ndarray:
    """The numeric parameter vector [t0, x0, p, r(t0 + T tau_i) for all sample taus]."""
    pr = nlp.prob
    t0 = pr.t0 if t0 is None else real(t0, "t0")
    parts = [np.array([t0])]
    x0 = initial_state_argument(pr, x0)
    if x0 is not None:
        parts.append(x0)
    parts.append(pr.parameter_vector(params))
    if pr.nr:
        T = float(pr.time)
        parts.append(pr.reference_samples(t0 + T * nlp.reference_taus).ravel())
    return np.concatenate(parts)
