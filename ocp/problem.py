"""The optimal control problem DSL.

An ``OCP`` states the lecture's problem

    minimise   E(x(T), p, T) + integral_{t0}^{t0+T} L(x, u, p, t, r(t)) dt
               [+ sum_k l(x_k, u_k, p, t_k, r(t_k)) over the grid nodes]
    subject to x' = f(x, u, p, t),
               lb_h <= h(x, u, p, t, r(t)) <= ub_h   (path constraints, h <= 0 by default),
               x(t0) = x0 (fixed or a parameter set at solve time),
               e(x(T), p, T) = 0 and final bounds,
               T fixed or free in [T_lb, T_ub],

with states, controls and parameters declared as named CasADi SX symbols. Time-varying
references r(t) are symbols bound to signals; each transcription samples them on its own grid.
Constraints may be written as comparisons, as in CasADi's Opti: 'a <= b', 'a >= b', 'a == b'
and 'bounded(lb, a, ub)'; 'maximize(expr)' flips the objective's sense.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import validate
from .signals import Signal, as_signal

ArrayLike = float | Sequence[float] | np.ndarray


@dataclass(frozen=True)
class Variable:
    """A declared vector of states, controls, parameters or references."""

    name: str
    symbol: ca.SX
    lb: np.ndarray
    ub: np.ndarray
    scale: np.ndarray
    guess: np.ndarray | Callable[[float], np.ndarray] | None = None
    labels: tuple[str, ...] = ()
    guess_in: str = "t"

    @property
    def size(self) -> int:
        return self.symbol.shape[0]


@dataclass(frozen=True)
class Constraint:
    """``lb <= expr <= ub``; soft constraints get an exact L1 penalty ``weight * |violation|``."""

    expr: ca.SX
    lb: np.ndarray
    ub: np.ndarray
    soft: bool = False
    weight: float = 1e3
    name: str = ""


@dataclass(frozen=True)
class Measurement:
    """A measured output y = h(x, p) with the standard deviation 'std' of its noise."""

    name: str
    expr: ca.SX
    std: np.ndarray

    @property
    def size(self) -> int:
        return self.expr.shape[0]


@dataclass(frozen=True)
class FreeTime:
    """A free final time T in [lb, ub] with an initial guess."""

    lb: float
    ub: float
    guess: float


def _as_expr(value, what: str) -> ca.SX:
    """Turn a CasADi SX expression, a number, or a list of these into an SX column."""
    if isinstance(value, ca.MX):
        raise TypeError(
            f"{what}: got a CasADi MX expression; build it from the SX symbols that "
            "OCP.state/control/parameter return"
        )
    if isinstance(value, (list, tuple)):
        if not value:
            raise ValueError(f"{what}: empty list")
        return ca.vertcat(*[_as_expr(v, what) for v in value])
    if isinstance(value, (ca.SX, ca.DM)):
        return ca.SX(value)
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool):
        return ca.SX(float(value))
    if isinstance(value, np.ndarray) and value.dtype.kind in "fiu":
        return ca.SX(ca.DM(value.astype(float)))
    raise TypeError(
        f"{what} must be a CasADi expression of the declared symbols, got {type(value).__name__}"
    )


def _as_vector(value: ArrayLike | None, n: int, default: float, what: str) -> np.ndarray:
    """A finite vector of length n (a scalar broadcast), or the default where value is None."""
    if value is None:
        return np.full(n, default, dtype=float)
    return validate.vector(value, what, n, broadcast=True)


@dataclass(frozen=True)
class Bounded:
    """The double-sided constraint lb <= expr <= ub, as 'bounded(lb, expr, ub)' writes it."""

    lb: ArrayLike
    expr: ca.SX
    ub: ArrayLike


def bounded(lb: ArrayLike, expr, ub: ArrayLike) -> Bounded:
    """lb <= expr <= ub for 'path_constraint' and 'final_constraint' (Python cannot chain
    comparisons of symbols: 'lb <= a <= ub' asks for the truth value of 'lb <= a')."""
    return Bounded(lb, expr, ub)


#: CasADi's comparison and logic operations, by the symbol they are written with
_LOGIC_OPS = {
    ca.OP_LT: "<",
    ca.OP_LE: "<=",
    ca.OP_EQ: "==",
    ca.OP_NE: "!=",
    ca.OP_NOT: "not",
    ca.OP_AND: "and",
    ca.OP_OR: "or",
}
_CONNECTIVES = (ca.OP_NOT, ca.OP_AND, ca.OP_OR)


def _reject_logic(expr: ca.SX, what: str) -> None:
    """Raise ValueError if a comparison or logic node of ``expr`` is used as a number.

    Such a node is 0 or 1 with zero derivative almost everywhere, so a solver cannot move
    it. Only the condition of 'if_else' (and connectives of conditions) may hold one.
    """
    syms = ca.symvar(expr)
    f = ca.Function("check", [ca.vertcat(*syms)] if syms else [], [expr])
    logical: dict[int, int] = {}  # work slot -> the logic op that wrote it
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op in (ca.OP_INPUT, ca.OP_CONST, ca.OP_PARAMETER):
            logical.pop(f.instruction_output(k)[0], None)
            continue
        for i, slot in enumerate(f.instruction_input(k)):
            if slot in logical and not (
                op in _CONNECTIVES or (op == ca.OP_IF_ELSE_ZERO and i == 0)
            ):
                raise ValueError(
                    f"{what}: the comparison or logic node '{_LOGIC_OPS[logical[slot]]}' is "
                    "used as a number (it is 0 or 1, with zero derivative); state the "
                    "constraint as a comparison, 'a <= b', 'a >= b', 'a == b' or "
                    "'bounded(lb, a, ub)', or write the expression with fmin, fmax or if_else"
                )
        if op == ca.OP_OUTPUT:
            continue
        out = f.instruction_output(k)[0]
        if op in _LOGIC_OPS:
            logical[out] = op
        else:
            logical.pop(out, None)


def _comparison_rows(e: ca.SX, what: str) -> list[tuple[ca.SX, float, float]]:
    """Rows (h, lb, ub) of the scalar comparison ``e``: 'a <= b' (or '<') and 'a == b',
    with a constant side moved into the bounds; 'logic_and(c1, c2)' gives both rows."""
    if e.is_op(ca.OP_AND):
        return _comparison_rows(e.dep(0), what) + _comparison_rows(e.dep(1), what)
    if e.op() in (ca.OP_NE, ca.OP_OR, ca.OP_NOT):
        raise ValueError(
            f"{what}: '{_LOGIC_OPS[e.op()]}' does not state a constraint; use 'a <= b', "
            "'a >= b', 'a == b', 'bounded(lb, a, ub)' or 'logic_and' of comparisons"
        )
    a, b = e.dep(0), e.dep(1)
    for side in (a, b):
        _reject_logic(side, what)
    equal = e.is_op(ca.OP_EQ)
    if b.is_constant():
        c = float(b)
        return [(a, c if equal else -np.inf, c)]
    if a.is_constant():
        c = float(a)
        return [(b, c, c if equal else np.inf)]
    return [(a - b, 0.0 if equal else -np.inf, 0.0)]


def _constraint(value, lb, ub, default: tuple[float, float], what: str):
    """(expr, lb, ub) of a constraint given as a comparison, a 'bounded', or an expression
    with bounds (``default`` (lb, ub) where they are None)."""
    comparison = isinstance(value, Bounded)
    if comparison:
        e = _as_expr(value.expr, what)
        _reject_logic(e, what)
        n = e.numel()
        rows = None
        lo, hi = validate.bounds(value.lb, value.ub, what, n)
    else:
        e = ca.densify(ca.vec(_as_expr(value, what)))
        tops = [e[i].op() in _LOGIC_OPS for i in range(e.numel())]
        comparison = any(tops)
        if comparison and not all(tops):
            raise ValueError(
                f"{what}: mixes comparisons with plain expressions; give each entry as a "
                "comparison, or none"
            )
        if comparison:
            rows = [r for i in range(e.numel()) for r in _comparison_rows(e[i], what)]
            e = ca.vertcat(*[r[0] for r in rows])
            lo = np.array([r[1] for r in rows])
            hi = np.array([r[2] for r in rows])
        else:
            _reject_logic(e, what)
            n = e.numel()
            lo, hi = validate.bounds(lb, ub, what, n, default)
    if comparison and (lb is not None or ub is not None):
        raise ValueError(f"{what}: a comparison states its own bounds; do not pass lb or ub")
    return ca.vec(e), *validate.bounds(lo, hi, what, lo.size)


def _time_guess(lb: float, ub: float) -> float:
    """The default guess of a free final time in [lb, ub]: sqrt(lb ub), the middle of the
    bounds on a log scale (1 for [1e-3, 1e3]), or max(1, 2 lb) if T is unbounded above."""
    return float(np.sqrt(lb * ub)) if np.isfinite(ub) else max(1.0, 2.0 * lb)


class OCP:
    """An optimal control problem, declared symbol by symbol.

    Example (minimum-effort double integrator)::

        ocp = OCP("rest-to-rest")
        x = ocp.state("x", 2)
        u = ocp.control("u", 1, lb=-1, ub=1)
        ocp.dynamics(ca.vertcat(x[1], u))
        ocp.running_cost(u**2)
        ocp.initial_state([1, 0])
        ocp.final_state([0, 0])
        ocp.horizon(2.0)
    """

    def __init__(self, name: str = "ocp") -> None:
        self.name = name
        self.t = ca.SX.sym("t")
        self.T = ca.SX.sym("T")
        self.states: list[Variable] = []
        self.controls: list[Variable] = []
        self.parameters: list[Variable] = []
        self.parameter_values: dict[str, np.ndarray] = {}
        self.references: list[Variable] = []
        self.signals: dict[str, Signal] = {}
        self.f: ca.SX | None = None
        self.L: ca.SX = ca.SX(0)
        self.l: ca.SX = ca.SX(0)
        self.E: ca.SX = ca.SX(0)
        self.path: list[Constraint] = []
        self.final: list[Constraint] = []
        self.x0: np.ndarray | None = None
        self.x0_parametric = False
        self.t0 = 0.0
        self.time: float | FreeTime | None = None
        self.measurements: list[Measurement] = []
        self.objective_sign = 1.0
        self.meta: dict = {}

    # -- declarations -------------------------------------------------------------------
    def _declare(
        self,
        kind: list[Variable],
        name: str,
        size: int,
        lb,
        ub,
        scale,
        guess,
        labels=None,
        guess_in: str = "t",
    ) -> ca.SX:
        if not validate.text(name, "variable name").isidentifier():
            raise ValueError(f"variable name must be an identifier, got {name!r}")
        if name in ("t", "T"):
            raise ValueError(f"{name!r} is reserved for time (ocp.t) and the final time (ocp.T)")
        validate.choice(guess_in, f"{name} guess_in", ("t", "tau"))
        taken = {v.name for v in self.states + self.controls + self.parameters + self.references}
        if name in taken:
            raise ValueError(f"a variable named {name!r} is already declared")
        size = validate.integer(size, f"{name} size", minimum=1)
        lb_a, ub_a = validate.bounds(lb, ub, name, size)
        sc = _as_vector(scale, size, 1.0, f"{name} scale")
        if (sc <= 0).any():
            raise ValueError(f"{name} scale must be positive, got {sc}")
        if callable(guess) and kind is not self.states:
            raise TypeError(
                f"{name}: a control guess at declaration is a constant; give a trajectory at "
                f"solve time, solve(..., guess={{{name!r}: f}})"
            )
        if guess is None or callable(guess):
            g = guess
        else:
            g = _as_vector(guess, size, 0.0, f"{name} guess")
        if labels is not None and len(labels) != size:
            raise ValueError(f"{name}: {len(labels)} labels for {size} entries")
        sym = ca.SX.sym(name, size)
        kind.append(Variable(name, sym, lb_a, ub_a, sc, g, tuple(labels or ()), guess_in))
        return sym

    def _components(self, name, size, labels, prefix: str) -> tuple[str, int, list | None]:
        """(name, size, labels) of a declaration whose name may be a list of component names.

        A list names the components (its length is the size); the vector is then called
        'prefix', or 'prefix1', 'prefix2', ... if that is taken.
        """
        if isinstance(name, str) or not isinstance(name, (list, tuple)):
            return name, size, labels
        if not name:
            raise ValueError("a list of component names needs at least one name")
        if not all(isinstance(n, str) and n for n in name):
            raise TypeError(f"component names must be non-empty strings, got {name!r}")
        if len(set(name)) != len(name):
            raise ValueError(f"component names must be distinct, got {name!r}")
        if labels is not None:
            raise ValueError("give the component names as the name list or as labels=, not both")
        if size not in (1, len(name)):
            raise ValueError(f"{len(name)} component names for size {size}")
        taken = {v.name for v in self.states + self.controls + self.parameters + self.references}
        i = 0
        while (var := f"{prefix}{i or ''}") in taken:
            i += 1
        return var, len(name), list(name)

    def state(
        self,
        name: str | Sequence[str],
        size: int = 1,
        lb=None,
        ub=None,
        scale=None,
        guess=None,
        labels=None,
        guess_in: str = "t",
    ) -> ca.SX:
        """Declare a state vector with simple bounds ``lb <= x <= ub`` and nominal ``scale``.

        ``name`` is the vector's name, or the list of its component names, as in
        ocp.state(["p [m]", "theta [rad]"]), which is ocp.state("x", 2, labels=[...]).
        ``guess`` is a constant or a function that transcriptions use as their initial
        guess: of time t (``guess_in='t'``, for example the reference) or of the normalised
        time tau = (t - t0) / T in [0, 1] (``guess_in='tau'``, which needs no guess of a free
        final time); ``labels`` name the entries in plots, summaries and CSV headers
        ('p [m]' gives the unit).
        """
        name, size, labels = self._components(name, size, labels, "x")
        return self._declare(self.states, name, size, lb, ub, scale, guess, labels, guess_in)

    def control(
        self,
        name: str | Sequence[str],
        size: int = 1,
        lb=None,
        ub=None,
        scale=None,
        guess=None,
        labels=None,
    ) -> ca.SX:
        """Declare a control vector with simple bounds and nominal scale; ``name`` and
        ``labels`` as for 'state' (a list of component names makes a vector 'u')."""
        name, size, labels = self._components(name, size, labels, "u")
        return self._declare(self.controls, name, size, lb, ub, scale, guess, labels)

    def parameter(self, name: str, size: int = 1, value: ArrayLike | None = None) -> ca.SX:
        """Declare a parameter; its ``value`` may be given now or at solve time."""
        sym = self._declare(self.parameters, name, size, None, None, None, None)
        if value is not None:
            self.parameter_values[name] = _as_vector(value, size, 0.0, f"parameter {name}")
        return sym

    def reference(self, name: str, signal, size: int | None = None) -> ca.SX:
        """Declare a time-varying reference r(t) bound to ``signal``.

        ``signal`` is a function of time returning an array, or a sampled trajectory
        ``(times, values)`` (linearly interpolated), or a ``Signal``. Backends sample it at
        every time where they evaluate costs or constraints, including the terminal node.
        """
        sig = as_signal(signal, validate.optional(validate.integer, size, "reference size", 1))
        sym = self._declare(self.references, name, sig.size, None, None, None, None)
        self.signals[name] = sig
        return sym

    # -- problem functions ---------------------------------------------------------------
    def dynamics(self, f) -> None:
        """Set the dynamics x' = f(x, u, p, t)."""
        self.f = _as_expr(f, "dynamics")

    def running_cost(self, L) -> None:
        """Add L(x, u, p, t, r) to the integrand of the cost."""
        self.L = self.L + self._scalar(L, "running cost")

    def stage_cost(self, l) -> None:
        """Add the discrete-time cost sum_{k=0}^{N-1} l(x_k, u_k, p, t_k, r_k) over the grid
        nodes (as in discrete MPC formulations; not scaled by the interval length)."""
        self.l = self.l + self._scalar(l, "stage cost")

    def terminal_cost(self, E) -> None:
        """Add E(x(T), p, T, r(T)) to the cost (use ``ocp.T`` for minimum time)."""
        self.E = self.E + self._scalar(E, "terminal cost")

    def minimize_time(
        self, lb: float = 1e-3, ub: float = np.inf, guess: float | None = None
    ) -> None:
        """Minimum-time problem: free final time T in [lb, ub] and J = T (the guess rule is
        free_time's)."""
        self.free_time(lb, ub, guess)
        self.terminal_cost(self.T)

    def maximize(self, expr) -> None:
        """Maximise the terminal expression expr(x(T), p, T); costs declared by the other
        verbs count as penalties, so the problem is max expr - J. The solver minimises
        -expr + J; 'Solution.objective' reports expr - J, in the user's sign."""
        self.E = self.E - self._scalar(expr, "maximised expression")
        self.objective_sign = -1.0

    @staticmethod
    def _scalar(value, what: str) -> ca.SX:
        e = _as_expr(value, what)
        if e.numel() != 1:
            raise ValueError(f"{what} must be scalar, got shape {e.shape}")
        return e

    def path_constraint(
        self, h, lb=None, ub=None, soft: bool = False, weight: float = 1e3, name: str = ""
    ) -> None:
        """Add the path constraint ``lb <= h(x, u, p, t, r) <= ub`` (default ``h <= 0``).

        ``h`` may be a comparison instead, which states its own bounds: 'a <= b', 'a >= b',
        'a == b' (entrywise for vectors), 'bounded(lb, a, ub)', or 'ca.logic_and' of comparisons.
        Any other use of a comparison or logic node is a ValueError. A soft constraint is
        relaxed by slacks s >= 0 with the exact L1 penalty weight * s.
        """
        what = f"path constraint {validate.text(name, 'path constraint name') or len(self.path)}"
        soft = validate.flag(soft, f"{what} soft")
        weight = validate.positive(weight, f"{what} weight")
        e, lo, hi = _constraint(h, lb, ub, (-np.inf, 0.0), what)
        self.path.append(Constraint(e, lo, hi, soft, weight, name))

    def initial_state(self, value: ArrayLike | None = None) -> None:
        """Fix x(t0) = value, or (value None) make x0 a parameter given at solve time."""
        if value is None:
            self.x0, self.x0_parametric = None, True
        else:
            self.x0 = validate.vector(value, "initial state", self.nx, broadcast=True)
            self.x0_parametric = False

    def final_constraint(self, e, lb=None, ub=None) -> None:
        """Add the endpoint condition ``lb <= e(x(T), p, T) <= ub`` (default e = 0), or a
        comparison as 'path_constraint' takes it ('x[0] >= 1', 'bounded(0, x[1], 2)')."""
        what = "final constraint"
        ex, lo, hi = _constraint(e, lb, ub, (0.0, 0.0), what)
        self.final.append(Constraint(ex, lo, hi))

    def final_state(self, value, mask: ArrayLike | None = None) -> None:
        """Endpoint condition x_i(T) = value_i for the fixed components: those whose value is
        not None (``final_state([None, 5, 45, 0])``), or, with a boolean ``mask``, those
        where it is true. The default guess interpolates the fixed components and holds the
        others at x0."""
        n = self.nx
        items = list(np.ravel(np.asarray(value, dtype=object)))
        if len(items) == 1 and n > 1:
            items = items * n
        if len(items) != n:
            raise ValueError(f"final state must have {n} entries, got {len(items)}")
        fixed = np.array([v is not None for v in items])
        if mask is not None:
            m = np.asarray(mask)
            if m.dtype != bool or m.size != n:
                raise ValueError(f"final state mask must be {n} booleans, got {mask!r}")
            if np.any(m.ravel() & ~fixed):
                raise ValueError("final state: the mask selects a component whose value is None")
            fixed = m.ravel()
        if not fixed.any():
            raise ValueError("final state: no component is fixed")
        idx = np.flatnonzero(fixed)
        values = _as_vector([items[i] for i in idx], idx.size, 0.0, "final state")
        self.final.append(Constraint(self.x[idx.tolist()], values, values))

    def horizon(self, T: float) -> None:
        """A fixed horizon of ``T`` seconds."""
        self.time = validate.positive(T, "horizon T")

    def free_time(self, lb: float, ub: float = np.inf, guess: float | None = None) -> None:
        """A free final time T with ``lb <= T <= ub`` (ub may be inf).

        The default guess is sqrt(lb ub), the middle of the bounds on a log scale (1 for
        [1e-3, 1e3]), or max(1, 2 lb) when T is unbounded above; minimize_time shares it.
        """
        lb = validate.positive(lb, "free time lb")
        ub = validate.positive(ub, "free time ub", finite=False)
        if lb > ub:
            raise ValueError(f"free time bounds must satisfy 0 < lb <= ub, got [{lb}, {ub}]")
        g = _time_guess(lb, ub) if guess is None else validate.positive(guess, "free time guess")
        if not (lb <= g <= ub and np.isfinite(g)):
            raise ValueError(f"free time guess {g} outside its bounds [{lb}, {ub}]")
        self.time = FreeTime(float(lb), float(ub), g)

    def measurement(self, name: str, h, std: ArrayLike = 1.0) -> None:
        """Declare a measured output y = h(x, p) + v with noise v ~ N(0, diag(std^2)).

        'h' is an expression of the states and parameters (for example a position, or a
        parameter as a sensor offset); 'std' is in the units of h, a scalar or one per entry.
        Estimators select measurements by 'name'.
        """
        if not validate.text(name, "measurement name").isidentifier():
            raise ValueError(f"measurement name must be an identifier, got {name!r}")
        if name in {m.name for m in self.measurements}:
            raise ValueError(f"a measurement named {name!r} is already declared")
        e = ca.vec(_as_expr(h, f"measurement {name}"))
        sd = _as_vector(std, e.numel(), 1.0, f"measurement {name} std")
        if not np.all(np.isfinite(sd) & (sd > 0)):
            raise ValueError(f"measurement {name}: std must be positive and finite, got {sd}")
        self.measurements.append(Measurement(name, e, sd))

    # -- stacked views -------------------------------------------------------------------
    @staticmethod
    def _stack(vs: list[Variable], attr: str) -> np.ndarray:
        return np.concatenate([getattr(v, attr) for v in vs]) if vs else np.zeros(0)

    @property
    def x(self) -> ca.SX:
        return ca.vertcat(*[v.symbol for v in self.states]) if self.states else ca.SX(0, 1)

    @property
    def u(self) -> ca.SX:
        return ca.vertcat(*[v.symbol for v in self.controls]) if self.controls else ca.SX(0, 1)

    @property
    def p(self) -> ca.SX:
        syms = [v.symbol for v in self.parameters]
        return ca.vertcat(*syms) if syms else ca.SX(0, 1)

    @property
    def r(self) -> ca.SX:
        syms = [v.symbol for v in self.references]
        return ca.vertcat(*syms) if syms else ca.SX(0, 1)

    @property
    def nx(self) -> int:
        return sum(v.size for v in self.states)

    @property
    def nu(self) -> int:
        return sum(v.size for v in self.controls)

    @property
    def free_final_time(self) -> bool:
        return isinstance(self.time, FreeTime)

    def compile(self) -> CompiledOCP:
        """Validate the declaration and return its CasADi functions."""
        from .compiled import compile_ocp

        return compile_ocp(self)


@dataclass
class CompiledOCP:
    """An OCP as CasADi functions with a common signature, ready for a transcription.

    f(x, u, p, t, r) -> x';  L(x, u, p, t, r);  l(x, u, p, t, r) (stage cost);  E(x, p, T, r);
    h(x, u, p, t, r) with bounds [h_lb, h_ub] (soft rows flagged);  e(x, p, T) with bounds.
    x_guess(tau, T) is the declared state guess at tau in [0, 1] for the final time T;
    x_final the final state where the endpoint conditions pin it (NaN where free, None if
    nothing is pinned); objective_sign is -1 after 'maximize' (the reported objective is
    objective_sign times the minimised one).
    """

    name: str
    nx: int
    nu: int
    np_: int
    nr: int
    f: ca.Function
    L: ca.Function
    l: ca.Function
    E: ca.Function
    h: ca.Function
    h_lb: np.ndarray
    h_ub: np.ndarray
    h_soft: np.ndarray
    h_weight: np.ndarray
    e: ca.Function
    e_lb: np.ndarray
    e_ub: np.ndarray
    x_lb: np.ndarray
    x_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    x_scale: np.ndarray
    u_scale: np.ndarray
    x_guess: Callable[[float, float], np.ndarray] | None
    u_guess: np.ndarray
    x0: np.ndarray | None
    x0_parametric: bool
    x_final: np.ndarray | None
    t0: float
    time: float | FreeTime
    parameter_values: dict[str, np.ndarray]
    parameter_names: list[tuple[str, int]]
    signals: list[Signal]
    state_names: list[str] = field(default_factory=list)
    control_names: list[str] = field(default_factory=list)
    #: y(x, p): the declared measurements stacked, their noise std and (name, size) in order
    y: ca.Function | None = None
    y_std: np.ndarray = field(default_factory=lambda: np.zeros(0))
    measurement_names: list[tuple[str, int]] = field(default_factory=list)
    state_variables: list[tuple[str, int]] = field(default_factory=list)
    control_variables: list[tuple[str, int]] = field(default_factory=list)
    objective_sign: float = 1.0

    @property
    def free_final_time(self) -> bool:
        return isinstance(self.time, FreeTime)

    @property
    def T_guess(self) -> float:
        """The fixed horizon, or the guess of a free final time."""
        return self.time.guess if self.free_final_time else float(self.time)

    def parameter_vector(self, params: dict[str, ArrayLike] | None = None) -> np.ndarray:
        """Assemble the numeric parameter vector from declared values and overrides."""
        values = {**self.parameter_values, **(params or {})}
        unknown = set(values) - {n for n, _ in self.parameter_names}
        if unknown:
            raise ValueError(f"unknown parameters: {sorted(unknown)}")
        out = []
        for name, size in self.parameter_names:
            if name not in values:
                raise ValueError(f"parameter {name!r} has no value: pass params={{{name!r}: ...}}")
            out.append(_as_vector(values[name], size, 0.0, f"parameter {name}"))
        return np.concatenate(out) if out else np.zeros(0)

    def reference_samples(self, times: np.ndarray) -> np.ndarray:
        """All references stacked, sampled at ``times``: shape (len(times), nr)."""
        if not self.signals:
            return np.zeros((len(times), 0))
        return np.hstack([s(times) for s in self.signals])
