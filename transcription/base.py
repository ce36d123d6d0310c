"""The transcription interface: an OCP and a time grid become a stage-ordered NLP.

A backend subclasses ``Transcription`` and implements ``build(ctx)``, using the ``Context``
for everything the backends share: time and the free final time, the parameter vector,
reference samples, bounds, scaled variables, path constraints (hard or soft), the terminal
cost and endpoint conditions. Registering a name makes it selectable by that name.
"""

from __future__ import annotations

import ast
import inspect
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import ClassVar

import casadi as ca
import numpy as np
import scipy.sparse as sp

from nmpc.ocp.problem import OCP, CompiledOCP, FreeTime
from nmpc.ocp.validate import integer

from .nlp import NLP, NLPBuilder, shift_matrix

METHODS: dict[str, type[Transcription]] = {}


def registered(table: dict[str, type], what: str, name: str) -> Callable[[type], type]:
    """A class decorator that puts a class into 'table' under 'name' (and names it so), for a
    registry of 'what' (transcriptions, estimators, ...)."""

    def deco(cls: type) -> type:
        if name in table and table[name] is not cls:
            raise ValueError(f"a {what} named {name!r} is already registered")
        table[name] = cls
        cls.name = name
        return cls

    return deco


def register(name: str) -> Callable[[type[Transcription]], type[Transcription]]:
    """Class decorator: make a backend selectable as method=name."""
    return registered(METHODS, "transcription", name)


def parse_spec(spec: str) -> tuple[str, dict]:
    """'collocation:degree=3,scheme=radau' -> ('collocation', {'degree': 3, 'scheme': 'radau'})."""
    name, _, rest = spec.partition(":")
    options = {}
    for item in filter(None, (s.strip() for s in _split_top_level(rest))):
        key, eq, value = item.partition("=")
        if not eq:
            raise ValueError(f"method option {item!r} in {spec!r} is not key=value")
        try:
            options[key.strip()] = ast.literal_eval(value.strip())
        except (ValueError, SyntaxError):
            options[key.strip()] = value.strip()
    return name.strip(), options


def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets: 'a=1,b=(1,2)' -> ['a=1', 'b=(1,2)']."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += ch in "([{"
        depth -= ch in ")]}"
        if ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def get_method(method: str | Transcription | type[Transcription], **options) -> Transcription:
    """Resolve a name (optionally 'name:key=value,...'), class or instance (as solve_ivp's
    ``method``) into an instance."""
    if isinstance(method, Transcription):
        return method.replace(**options) if options else method
    if isinstance(method, type) and issubclass(method, Transcription):
        return _construct(method, options)
    if isinstance(method, str):
        method, spec_options = parse_spec(method)
        options = {**spec_options, **options}
        if method not in METHODS:
            raise ValueError(f"unknown transcription {method!r}; choose from {sorted(METHODS)}")
        return _construct(METHODS[method], options)
    raise TypeError(f"method must be a name, a Transcription class or instance, got {method!r}")


def _construct(cls: type[Transcription], options: dict) -> Transcription:
    allowed = [p for p in inspect.signature(cls.__init__).parameters if p != "self"]
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise TypeError(f"{cls.__name__} has no option(s) {unknown}; its options are {allowed}")
    return cls(**options)


class Transcription(ABC):
    """Maps an OCP on a grid of N intervals to an NLP.

    ``grid`` optionally gives the normalised breakpoints 0 = tau_0 < ... < tau_N = 1 of a
    non-uniform grid; interval k then spans [t0 + T tau_k, t0 + T tau_{k+1}].
    """

    name: ClassVar[str] = ""

    def __init__(self, N: int = 50, grid: Sequence[float] | None = None) -> None:
        if grid is not None:
            g = np.asarray(grid, dtype=float)
            if g.ndim != 1 or g.size < 2 or g[0] != 0 or g[-1] != 1 or np.any(np.diff(g) <= 0):
                raise ValueError("grid must increase strictly from 0 to 1")
            N = g.size - 1
        self.N = integer(N, "N", minimum=1)
        self._grid = None if grid is None else np.asarray(grid, dtype=float)

    @property
    def grid(self) -> np.ndarray:
        return np.linspace(0.0, 1.0, self.N + 1) if self._grid is None else self._grid

    def replace(self, **options) -> Transcription:
        """A copy with some options changed (``N=...`` drops a custom grid)."""
        kwargs = {k: getattr(self, k) for k in self._options() if k != "grid"}
        kwargs["grid"] = None if "N" in options else self._grid
        kwargs.update(options)
        return _construct(type(self), kwargs)

    def _options(self) -> list[str]:
        return [p for p in inspect.signature(type(self).__init__).parameters if p != "self"]

    def __repr__(self) -> str:
        """The class with N and every option that differs from its default."""
        params = inspect.signature(type(self).__init__).parameters
        opts = [f"N={self.N}"] + [
            f"{k}={getattr(self, k)!r}"
            for k in self._options()
            if k not in ("N", "grid") and getattr(self, k) != params[k].default
        ]
        return f"{type(self).__name__}({', '.join(opts)})"

    @property
    def symbols(self) -> type:
        """The CasADi symbol type of the NLP: ca.SX, or ca.MX for a chain of function calls."""
        return ca.SX

    def transcribe(self, ocp: OCP | CompiledOCP) -> NLP:
        """Build the NLP of ``ocp`` on this transcription's grid."""
        prob = ocp.compile() if isinstance(ocp, OCP) else ocp
        ctx = Context(prob, self.grid, self.symbols)
        self.build(ctx)
        return ctx.finish(self)

    @abstractmethod
    def build(self, ctx: Context) -> None:
        """Append the stages' variables and constraints and the cost to ``ctx``."""

    #: the degree of the control in the local time of an interval (0: held)
    control_degree: int = 0

    def interval_controls(self, ctx: Context, s) -> ca.SX:
        """The control at the local time s in [0, 1] of every interval, nu x N (default:
        held from the interval start)."""
        return ca.horzcat(*ctx.node_u)

    def for_mpc(self) -> Transcription:
        """The transcription a receding-horizon controller uses: this one, with any default
        chosen for a plant that holds each control for a sampling period."""
        return self

    def coefficient_shift(self, ctx: Context) -> sp.csr_matrix | None:
        """The warm-start shift of backend-specific ('coef') variables, if any."""
        return None


def lagrangian_hessian(w: ca.MX, p: ca.MX, f: ca.MX, g: ca.MX) -> ca.Function:
    """(x, p, lam_f, lam_g) -> triu(d/dw grad_w (lam_f f + lam_g' g)), nlpsol's 'hess_lag'."""
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.shape[0])
    H = ca.jacobian(ca.gradient(lam_f * f + ca.dot(lam_g, g), w), w)
    return ca.Function(
        "hess_lag",
        [w, p, lam_f, lam_g],
        [ca.triu(H)],
        ["x", "p", "lam_f", "lam_g"],
        ["hess_gamma_x_x"],
    )


def piecewise(tau, grid: np.ndarray, values):
    """The columns of ``values`` (n x N, SX or MX) as a function constant on the intervals
    [grid_k, grid_k+1): v_0 + sum_k (v_k - v_k-1) [tau >= grid_k], k = 1..N-1."""
    out = values[:, 0]
    for k in range(1, values.shape[1]):
        out = out + (values[:, k] - values[:, k - 1]) * (tau >= float(grid[k]))
    return out


class Context:
    """Shared building blocks for a transcription of one compiled OCP."""

    def __init__(self, prob: CompiledOCP, grid: np.ndarray, sym: type = ca.SX) -> None:
        self.prob = prob
        self.grid = grid
        self.N = len(grid) - 1
        self.sym = sym
        self.b = NLPBuilder(sym)
        self.t0 = sym.sym("t0")
        self.x0 = (
            sym.sym("x0", prob.nx)
            if prob.x0_parametric
            else ca.DM(prob.x0 if prob.x0 is not None else np.zeros(prob.nx))
        )
        self.p = sym.sym("p", prob.np_)
        self._refs: dict[float, ca.SX] = {}
        self.T: ca.SX | float
        self.T_index: int | None = None
        self.T_scale = 1.0
        self.node_x: list[ca.SX] = []
        self.node_u: list[ca.SX] = []
        self.fine_points: list[tuple[float, ca.SX, ca.SX]] = []
        self.coefficients: list[ca.SX] = []
        self._started = False
        self._u_rows = self._rows_depending_on_u()
        self._stage_cost = not prob.l(*prob.l.sx_in()).is_zero()

    # -- time, parameters, references ------------------------------------------------------
    def stage(self) -> None:
        """Open the next stage; the first one holds the free final time, if any."""
        self.b.stage()
        if not self._started:
            self._started = True
            tm = self.prob.time
            if isinstance(tm, FreeTime):
                self.T_index = self.b.nw
                self.T_scale = max(abs(tm.guess), 1e-3)
                self.T = self.b.variable("T", 1, tm.lb, tm.ub, self.T_scale, "T", 0.0, tm.guess)
            else:
                self.T = float(tm)

    def h(self, k: int):
        """Length of interval k: h_k = T (tau_{k+1} - tau_k)."""
        return self.T * float(self.grid[k + 1] - self.grid[k])

    def tau(self, k: int, s: float) -> float:
        """Normalised horizon time of the point s in [0, 1] of interval k."""
        if k == self.N:
            return 1.0
        return float(self.grid[k] + s * (self.grid[k + 1] - self.grid[k]))

    def time(self, tau: float):
        """t = t0 + T tau."""
        return self.t0 + self.T * tau

    def reference(self, tau: float) -> ca.SX:
        """The reference r(t0 + T tau) as a parameter sampled at solve time."""
        key = round(float(tau), 12)
        if key not in self._refs:
            self._refs[key] = self.sym.sym(f"r_{len(self._refs)}", self.prob.nr)
        return self._refs[key]

    # -- variables -------------------------------------------------------------------------
    def state(self, tau: float, free: bool = False, defer: bool = False) -> ca.SX:
        """A state variable at tau with the state bounds (none when ``free``); ``defer``
        places it at the start of the next stage."""
        pr = self.prob
        lb, ub = (-np.inf, np.inf) if free else (pr.x_lb, pr.x_ub)
        return self.b.variable("x", pr.nx, lb, ub, pr.x_scale, "x", tau, defer=defer)

    def control(self, tau: float) -> ca.SX:
        """A control variable at tau with the control bounds and guess."""
        pr = self.prob
        return self.b.variable("u", pr.nu, pr.u_lb, pr.u_ub, pr.u_scale, "u", tau, guess=pr.u_guess)

    def initial_condition(self, x: ca.SX) -> None:
        """x(t0) = x0 (fixed or parametric); nothing if the initial state is free."""
        if self.prob.x0 is not None or self.prob.x0_parametric:
            self.b.constraint((x - self.x0) / ca.DM(self.prob.x_scale), 0, 0, "x0", 0.0)

    @property
    def x0_given(self) -> bool:
        """Whether x(t0) is fixed or a parameter (else it is free within the state bounds)."""
        return self.prob.x0 is not None or self.prob.x0_parametric

    def initial_node(self) -> ca.SX:
        """Open the first stage with the state x_0 as a variable and x_0 = x0 (a given x0
        lifts the state bounds from x_0: a measured state is what it is)."""
        self.stage()
        x = self.state(0.0, free=self.x0_given)
        self.initial_condition(x)
        return x

    def interval_control(self, k: int, x: ca.SX) -> ca.SX:
        """Open stage k (k > 0) with the held control u_k and the path constraints at t_k."""
        if k:
            self.stage()
        u = self.control(self.tau(k, 0.0))
        self.path(x, u, self.tau(k, 0.0), first=k == 0)
        return u

    def gap(self, x_next: ca.SX, x_end: ca.SX, tau: float) -> None:
        """Continuity x_{k+1} - x(t_{k+1}^-) = 0, scaled by the state scale."""
        self.b.constraint((x_next - x_end) / ca.DM(self.prob.x_scale), 0, 0, "gap", tau)

    def state_bounds(self, x: ca.SX, tau: float) -> None:
        """The state bounds as constraints (for states that are not NLP variables)."""
        pr = self.prob
        finite = np.flatnonzero(np.isfinite(pr.x_lb) | np.isfinite(pr.x_ub))
        if finite.size:
            sc = pr.x_scale[finite]
            self.b.constraint(
                x[finite.tolist()] / ca.DM(sc),
                pr.x_lb[finite] / sc,
                pr.x_ub[finite] / sc,
                "xb",
                tau,
            )

    def node(self, x: ca.SX, u: ca.SX | None) -> None:
        """Record a node state (and the control of the interval it starts, adding the
        stage cost l(x_k, u_k, p, t_k, r_k))."""
        self.node_x.append(x)
        if u is not None:
            if self._stage_cost:
                tau = self.tau(len(self.node_u), 0.0)
                self.add_cost(self.prob.l(x, u, self.p, self.time(tau), self.reference(tau)))
            self.node_u.append(u)

    def fine(self, tau: float, x: ca.SX, u: ca.SX) -> None:
        """Record a point of the dense trajectory."""
        self.fine_points.append((tau, x, u))

    # -- problem functions at a point --------------------------------------------------------
    def dynamics(self, x: ca.SX, u: ca.SX, tau: float) -> ca.SX:
        return self.prob.f(x, u, self.p, self.time(tau), self.reference(tau))

    def running_cost(self, x: ca.SX, u: ca.SX, tau: float) -> ca.SX:
        return self.prob.L(x, u, self.p, self.time(tau), self.reference(tau))

    def add_cost(self, J: ca.SX) -> None:
        self.b.cost = self.b.cost + J

    def _rows_depending_on_u(self) -> np.ndarray:
        """Path-constraint rows that involve u (the only ones imposed at the first node)."""
        h = self.prob.h
        if h.numel_out(0) == 0:
            return np.zeros(0, dtype=bool)
        sx = h.sx_in()
        out = h(*sx)
        return np.array([ca.depends_on(out[i], sx[1]) for i in range(out.shape[0])], dtype=bool)

    def path(self, x: ca.SX, u: ca.SX, tau: float, first: bool = False) -> None:
        """Impose lb <= h(x, u, p, t, r) <= ub at tau; soft rows get slacks s >= 0 with
        lb - s <= h <= ub + s and the exact L1 penalty weight * s in the cost. At the
        ``first`` node of a given x0 only the rows that involve u are imposed."""
        pr = self.prob
        if pr.h.numel_out(0) == 0:
            return
        hv = pr.h(x, u, self.p, self.time(tau), self.reference(tau))
        given = first and self.x0_given
        keep = self._u_rows if given else np.ones(pr.h_lb.size, dtype=bool)
        hard = np.flatnonzero(keep & ~pr.h_soft)
        soft = np.flatnonzero(keep & pr.h_soft)
        if hard.size:
            self.b.constraint(hv[hard.tolist()], pr.h_lb[hard], pr.h_ub[hard], "h", tau)
        if soft.size:
            s = self.b.variable("s", soft.size, 0.0, np.inf, 1.0, "slack", tau)
            hs = hv[soft.tolist()]
            self.b.constraint(hs + s, pr.h_lb[soft], np.inf, "hs_lo", tau)
            self.b.constraint(hs - s, -np.inf, pr.h_ub[soft], "hs_hi", tau)
            self.add_cost(ca.dot(ca.DM(pr.h_weight[soft]), s))

    def terminal_stage(self, xN: ca.SX, u_last: ca.SX) -> None:
        """The last stage: node N with its path constraints, terminal cost and conditions."""
        self.stage()
        self.node(xN, None)
        self.fine(1.0, xN, u_last)
        self.path(xN, u_last, 1.0)
        self.terminal(xN)

    def terminal(self, xN: ca.SX) -> None:
        """Terminal cost E(x_N, p, T, r(T)) and endpoint conditions e(x_N, p, T)."""
        pr = self.prob
        self.add_cost(pr.E(xN, self.p, self.T, self.reference(1.0)))
        if pr.e.numel_out(0):
            self.b.constraint(pr.e(xN, self.p, self.T), pr.e_lb, pr.e_ub, "e", 1.0)

    # -- assembly --------------------------------------------------------------------------
    def finish(self, method: Transcription) -> NLP:
        pr, b = self.prob, self.b
        w, lbw, ubw, w0, g, lbg, ubg = b.finish()
        taus = np.array(sorted(self._refs))
        refs = [self._refs[t] for t in taus]
        parts = {"t0": self.t0}
        if pr.x0_parametric:
            parts["x0"] = self.x0
        parts["p"] = self.p
        parts["r"] = ca.vertcat(*refs) if refs else self.sym(0, 1)
        slices, i = {}, 0
        for name, sym in parts.items():
            slices[name] = slice(i, i + sym.shape[0])
            i += sym.shape[0]
        P = ca.vertcat(*parts.values())
        T = self.T
        t_nodes = self.t0 + T * ca.DM(self.grid)
        if len(self.node_u) != self.N or len(self.node_x) != self.N + 1:
            raise RuntimeError(
                f"{type(method).__name__} recorded {len(self.node_x)} nodes and "
                f"{len(self.node_u)} controls for N = {self.N}"
            )
        trajectory = ca.Function(
            "trajectory",
            [w, P],
            [t_nodes, ca.horzcat(*self.node_x), ca.horzcat(*self.node_u)],
            ["w", "p"],
            ["t", "x", "u"],
        )
        pts = sorted(self.fine_points, key=lambda q: q[0])
        fine = ca.Function(
            "fine",
            [w, P],
            [
                self.t0 + T * ca.DM([q[0] for q in pts]),
                ca.horzcat(*[q[1] for q in pts]),
                ca.horzcat(*[q[2] for q in pts]),
            ],
            ["w", "p"],
            ["t", "x", "u"],
        )
        tau, s = self.sym.sym("tau"), self.sym.sym("s")
        grid = self.grid
        local = (tau - piecewise(tau, grid, ca.DM(grid[:-1]).T)) / piecewise(
            tau, grid, ca.DM(np.diff(grid)).T
        )
        pieces = ca.Function("pieces", [w, P, s], [method.interval_controls(self, s)])
        control = ca.Function("control", [w, P, tau], [piecewise(tau, grid, pieces(w, P, local))])
        dtau = float(self.grid[1] - self.grid[0])
        plain = [s for s in b.w_slots if s.kind != "coef"]
        S_w = shift_matrix(plain, w.shape[0], dtau)
        S_coef = method.coefficient_shift(self)
        if S_coef is not None:
            S_w = S_w + S_coef
        nlp = NLP(
            w=w,
            lbw=lbw,
            ubw=ubw,
            w0=w0,
            f=b.cost,
            g=g,
            lbg=lbg,
            ubg=ubg,
            p=P,
            param_slices=slices,
            reference_taus=taus,
            stages=b.stages,
            w_slots=b.w_slots,
            g_slots=b.g_slots,
            x_scale=pr.x_scale,
            u_scale=pr.u_scale,
            trajectory=trajectory,
            fine=fine,
            control=control,
            interval_controls=pieces,
            control_degree=method.control_degree,
            method=method,
            prob=pr,
            shift_w=S_w.tocsr(),
            shift_g=shift_matrix(b.g_slots, g.shape[0], dtau),
            T_index=self.T_index,
            T_scale=self.T_scale,
            hess_lag=lagrangian_hessian(w, P, b.cost, g) if self.sym is ca.MX else None,
        )
        return nlp
