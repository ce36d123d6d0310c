"""Receding-horizon control on any transcription and any solver.

Each step solves the OCP from the measured state x(t) = x,

    min  J(x(.), u(.))  over [t, t + T]  s.t. the OCP's constraints,

applies the first control and keeps the plan. The NLP and the solver are built once, with
the bounds in prepared buffers; a step writes the parameter vector (t0, x0, the reference
window sampled in one vectorised call on the backend's own grid, model parameters) into
the solver's input buffer, shifts the previous primal-dual solution by one interval (one
compiled gather from the solver's output buffers into its input buffers), calls the solver
and reads the first control by index. The plan is computed only when it is read. The first
(cold) solve uses the solver's own defaults, the later ones its warm-start options.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from functools import partial

import casadi as ca
import numpy as np

from nmpc.ocp.problem import OCP, CompiledOCP
from nmpc.ocp.validate import finite_vector, flag, optional, positive, real
from nmpc.transcription.buffered import BufferedFunction
from nmpc.transcription.guess import initial_guess
from nmpc.transcription.layout import LayoutError
from nmpc.transcription.nlp import NLP, nlp_parameters
from nmpc.transcription.solve import configure
from nmpc.transcription.solvers import check_limits

from .controller import Controller, StepInfo
from .lqr import discrete_lqr, linearize
from .recovery import VIOLATION_TOL, StateCheck, has_state_constraints, slot_map, soften

#: the share of the control period the default deadline leaves outside the solve
DEADLINE_MARGIN = 0.1


class MPC(Controller):
    """Model predictive control of 'ocp' (whose initial state must be parametric).

    'method' is any transcription and 'solver' any solver (each a name, class, instance
    or spec such as 'fatrop:max_iter=50'); 'options' are the solver's, 'compiled'
    compiles the NLP functions to C (cached on disk). 'N' intervals of 'dt' seconds (the
    horizon becomes N dt) or the OCP's own horizon. 'terminal_cost='lqr'' adds
    (x - x_ref)' P (x - x_ref) with P from the discrete algebraic Riccati equation of the
    sampled linearisation at 'target = (x_ref, u_ref)', the cost-to-go of the
    unconstrained problem there (a control Lyapunov function); 'terminal_set=alpha' adds
    the terminal constraint (x_N - x_ref)' P (x_N - x_ref) <= alpha.

    The deadline: each step must be done within the control period dt (the interval). By
    default ('max_time='period'') each solve is capped at (1 - DEADLINE_MARGIN) dt = 0.9 dt of
    wall time, the 10 % margin left for the rest of the step, where the solver has a
    wall-time limit (Ipopt; the others only count misses); 'max_time' in seconds sets another
    cap and 'max_time=None' none. 'max_iter' caps the iterations. A solve longer than dt is
    flagged 'deadline_missed' in the step information, with or without a cap.

    What a step applies, by what its solve returned:

    - converged: the new plan's first control;
    - capped (max_iter or max_time) at a finite iterate: that iterate becomes the plan and
      the next step's warm start (a real-time iteration), its first control is applied and
      the step flagged 'capped';
    - failed otherwise: the iterate w replaces the plan when it is finite and no worse than
      the last plan shifted by one interval (S w_plan, its initial state set to the measured
      one) by the constraint violation at the current state,
      V(w) = max(0, lbg - g(w, p), g(w, p) - ubg, lbw - w, w - ubw) over every constraint
      and bound of the NLP in its scaled units, p holding the measured state;
      else the old plan's control over the coming period is applied ('fallback') and its
      shifted warm start kept. Without any plan the iterate's first control is applied if
      finite, else the control guess.

    Recovery ('recovery=True', the default): while the measured state violates a hard state
    constraint (a state bound, or a hard path constraint on the state alone) by more than
    recovery.VIOLATION_TOL, each step solves the soft twin of the OCP instead
    (recovery.soften: those constraints, and the hard path constraints that involve the
    state, with slacks and the exact L1 penalty 'recovery_weight' per unit), flagged
    mode='recovery'; as soon as the state satisfies them it returns to the OCP, warm-started
    from the twin's plan. The twin is built at its first use (its build time is in that
    step's info.extra['build_time']), or at once with 'recovery='eager''.
    """

    shifts_by_interval = True

    def __init__(
        self,
        ocp: OCP | CompiledOCP,
        method="multiple_shooting",
        N: int | None = None,
        dt: float | None = None,
        *,
        solver="ipopt",
        compiled: bool = False,
        params: dict | None = None,
        options: dict | None = None,
        warm_start: bool = True,
        terminal_cost: str | None = None,
        target: tuple | None = None,
        terminal_set: float | None = None,
        max_iter: int | None = None,
        max_time: float | str | None = "period",
        recovery: bool | str = True,
        recovery_weight: float = 1e4,
        verbose: bool = False,
        **method_options,
    ) -> None:
        if not isinstance(ocp, (OCP, CompiledOCP)):
            raise TypeError(f"ocp must be an OCP, got {type(ocp).__name__}")
        dt = optional(positive, dt, "dt")
        warm_start = flag(warm_start, "warm_start")
        terminal_set = optional(positive, terminal_set, "terminal_set")
        if params is not None and not isinstance(params, dict):
            raise TypeError(f"params must be a dict of parameter values, got {params!r}")
        prob = ocp.compile() if isinstance(ocp, OCP) else ocp
        if not prob.x0_parametric:
            raise ValueError(
                "MPC needs an OCP whose initial state is a parameter: call ocp.initial_state() "
                "without a value"
            )
        if prob.free_final_time and (dt is not None or terminal_cost or terminal_set):
            raise ValueError(
                "dt, terminal_cost and terminal_set need a fixed horizon; the OCP has a free "
                "final time"
            )
        self.method, spec = configure(method, N, solver, options, method_options)
        self.method = self.method.for_mpc()
        if isinstance(max_time, str) and max_time != "period":
            raise TypeError(
                f"max_time must be a number of seconds, 'period' or None, got {max_time!r}"
            )
        check_limits(max_iter, None if max_time == "period" else max_time)
        if isinstance(recovery, str) and recovery != "eager":
            raise ValueError(f"recovery must be True, False or 'eager', got {recovery!r}")
        if recovery != "eager":
            recovery = flag(recovery, "recovery")  # 1 and 0 are refused
        recovery_weight = positive(recovery_weight, "recovery_weight")
        compiled = flag(compiled, "compiled")
        if dt is not None:
            if "grid" in method_options or getattr(self.method, "_grid", None) is not None:
                raise ValueError("give dt for a uniform grid, or a grid and the OCP's horizon")
            prob = dataclasses.replace(prob, time=self.method.N * float(dt))
        self.params = dict(params or {})
        if terminal_cost is not None or terminal_set is not None:
            prob, self.P = self._terminal_ingredients(prob, terminal_cost, target, terminal_set)
        self.prob = prob
        self.T = float(prob.time.guess if prob.free_final_time else prob.time)
        self.dt = float(self.method.grid[1] - self.method.grid[0]) * self.T
        if max_time == "period":
            cap = (1.0 - DEADLINE_MARGIN) * self.dt
            spec = spec.with_deadline(cap)
            max_time = cap if spec.wall_time_limit else None
        self.max_iter, self.max_time = max_iter, max_time
        limits = spec.limit_options(max_iter, max_time)
        self.nlp = self.method.transcribe(prob)
        self.warm_start = warm_start
        self.terminal = (terminal_cost, terminal_set)
        variants = {"cold": limits}
        if warm_start:
            variants["warm"] = {**spec.warm_variant(), **limits}
        self.solver = spec.prepare(self.nlp, compiled=compiled, verbose=verbose, variants=variants)
        self.nx, self.nu = prob.nx, prob.nu
        self._prepare_step(self.nlp)
        self._twin_args = dict(
            solver=spec,
            compiled=compiled,
            params=params,
            warm_start=warm_start,
            max_iter=max_iter,
            max_time=max_time,
            recovery=False,
            verbose=verbose,
        )
        self._recovery_weight = float(recovery_weight)
        self._twin: MPC | None = None
        self._twin_built_now = False
        self._check = StateCheck(prob) if recovery and has_state_constraints(prob) else None
        if self._check is not None and recovery == "eager":
            self._build_twin()
        self.reset()

    def _repr_rows(self) -> list[tuple[str, str]]:
        solver = self.solver.solver.name + (" (compiled)" if self.solver.compiled else "")
        options = ["warm start" if self.warm_start else "cold starts"]
        cost, alpha = self.terminal
        options += [f"terminal cost {cost}"] if cost else []
        options += [f"terminal set alpha = {alpha:.3g}"] if alpha is not None else []
        return [
            ("method", f"{self.method.name}, solver {solver}"),
            ("horizon", f"N = {self.method.N} intervals, T = {self.T:.4g} s"),
            ("NLP", f"{self.nlp.nw} variables, {self.nlp.ng} constraints"),
            ("options", ", ".join(options)),
        ]

    # -- set-up --------------------------------------------------------------------------
    def _terminal_ingredients(self, prob, kind, target, alpha):
        if kind not in (None, "lqr"):
            raise ValueError(f"terminal_cost must be None or 'lqr', got {kind!r}")
        if target is None:
            raise ValueError("terminal ingredients need target=(x_ref, u_ref)")
        x_ref = finite_vector(target[0], "target state", prob.nx)
        u_ref = finite_vector(target[1], "target control", prob.nu)
        dt = float(self.method.grid[1]) * float(prob.time)
        lin = linearize(prob, x_ref, u_ref, self.params)
        Ad, Bd, Qd, Rd, Sd = lin.discrete(dt)
        _, P = discrete_lqr(Ad, Bd, Qd, Rd, Sd)
        x = ca.SX.sym("x", prob.nx)
        p, T, r = (ca.SX.sym(n, k) for n, k in (("p", prob.np_), ("T", 1), ("r", prob.nr)))
        dx = x - x_ref
        V = ca.bilin(ca.DM(P), dx, dx)
        changes = {}
        if kind == "lqr":
            E = prob.E(x, p, T, r) + V
            changes["E"] = ca.Function(
                "terminal_cost", [x, p, T, r], [E], ["x", "p", "T", "r"], ["out"]
            )
        if alpha is not None:
            e = ca.vertcat(prob.e(x, p, T), V)
            changes["e"] = ca.Function(
                "final_constraints", [x, p, T], [e], ["x", "p", "T"], ["out"]
            )
            changes["e_lb"] = np.append(prob.e_lb, -np.inf)
            changes["e_ub"] = np.append(prob.e_ub, float(alpha))
        return dataclasses.replace(prob, **changes), P

    def _prepare_step(self, nlp: NLP) -> None:
        """Everything a step reuses: the parameter vector (the solver's own buffer), the
        warm-start shift bound to the solver's buffers, where the first control sits in w,
        the reference sample times."""
        self._b = b = self.solver.buffers
        self._p = b["p"]
        self._p[:] = nlp_parameters(nlp, np.zeros(self.nx), self.params, 0.0)
        self._slices = sl = nlp.param_slices
        self._x0_slot = next((s.index for s in nlp.w_slots if s.kind == "x" and s.tau == 0.0), None)
        self._x0_scale = 1.0 / nlp.x_scale
        x0_in_p = np.arange(sl["x0"].start, sl["x0"].stop)
        self._shift = self.solver.shift_function(
            nlp.shift_w, nlp.shift_g, self._x0_slot, (self._x0_slot, x0_in_p, self._x0_scale)
        )
        self._first_control = _first_control(nlp, self.prob, b)
        self._u0 = self._first_control.outputs["u0"]
        self._ref_times = self.T * nlp.reference_taus
        self._x_shape = (self.nx,)
        self._signals = self.prob.signals
        # the state the last plan predicts one interval on (x(t) before it is measured)
        S = nlp.shift_w[self._x0_slot] if self._x0_slot is not None else None
        self._predict = None if S is None else S.toarray() * nlp.x_scale[:, None]
        self._split = hasattr(self.solver, "linearize")

    def reset(self) -> None:
        self._accepted = None  # the SolveResult of the current plan
        self._warm: tuple | None = None  # its warm start shifted on by fallback steps
        self._since_plan = 0
        self._carry: np.ndarray | None = None  # a primal point to start the next solve from
        self._recovering = False
        if self._twin is not None:
            self._twin.reset()
        self.last = StepInfo()
        self._prepared: tuple | None = None  # (t, params, whether the solver linearised)

    # -- the step ------------------------------------------------------------------------
    def parameters(self, x: np.ndarray, t: float, params: dict | None = None) -> np.ndarray:
        """The NLP parameter vector for measured state x at time t (the solver's input
        buffer, which the next call overwrites)."""
        self.solver.settle()  # the last result reads its p from this buffer
        p, sl = self._p, self._slices
        p[sl["t0"]] = t
        p[sl["x0"]] = x
        if params:
            p[sl["p"]] = self.prob.parameter_vector({**self.params, **params})
        if self._signals:
            times = t + self._ref_times
            if len(self._signals) == 1:
                p[sl["r"]] = self._signals[0](times).ravel()
            else:
                p[sl["r"]] = np.hstack([s(times) for s in self._signals]).ravel()
        return p

    def _measured(self, x) -> np.ndarray:
        if type(x) is np.ndarray and x.shape == self._x_shape and x.dtype == np.float64:
            if math.isfinite(x.sum()):  # one reduction on the fast path
                return x
        return finite_vector(x, "measured state", self.nx)

    def prepare(self, t: float, params: dict | None = None) -> None:
        """The preparation phase of the step at time 't', before its state is measured.

        With a solver that splits its solve (rti), the last plan shifted by one interval is
        linearised, its predicted state x(t) standing in for the measurement; for other
        solvers (and before the first plan) the step is only announced. 'feedback(x)' then
        completes it, as does 'step(x, t)' with the same 't' and 'params'.
        """
        t = real(t, "t")
        if params is not None and not isinstance(params, dict):
            raise TypeError(f"params must be a dict of parameter values, got {params!r}")
        ready = self._split and self._accepted is not None and self.warm_start
        ready = ready and not self._recovering
        ready = ready and self._since_plan == 0 and self._predict is not None
        if ready:
            b = self._b
            self.parameters(self._predict @ b["x"], t, params)
            self._shift.run()
            self.solver.linearize("warm")
        self._prepared = (t, params, ready)

    def feedback(self, x: np.ndarray) -> np.ndarray:
        """The feedback phase: the step 'prepare(t)' announced, from the measured 'x'."""
        if self._prepared is None:
            raise RuntimeError("feedback(x) needs prepare(t) first")
        t, params, ready = self._prepared
        self._prepared = None
        if not ready:
            return self.step(x, t, params)
        x = self._measured(x)
        if self._check is not None and (
            self._recovering or self._check(x, self._p[self._slices["p"]], t) > VIOLATION_TOL
        ):
            return self.step(x, t, params)  # recovery, or its end: the whole step
        self._p[self._slices["x0"]] = x
        return self._finish(self.solver.feedback("warm"), x, self._p)

    def step(self, x: np.ndarray, t: float = 0.0, params: dict | None = None) -> np.ndarray:
        """Solve from the measured state 'x' at time 't'; return the first control."""
        if self._prepared is not None:
            if self._prepared[0] == t and self._prepared[1] is params:
                return self.feedback(x)
            self._prepared = None
        x = self._measured(x)
        if type(t) is not float or not math.isfinite(t):
            t = real(t, "t")
        if params is not None and not isinstance(params, dict):
            raise TypeError(f"params must be a dict of parameter values, got {params!r}")
        p = self.parameters(x, t, params)
        if self._check is not None:
            if self._check(x, p[self._slices["p"]], t) > VIOLATION_TOL:
                if self._twin is not None or self._try_build_twin():
                    return self._recovery_step(x, t, params)
            elif self._recovering:
                self._leave_recovery()
        b = self._b
        if self._carry is not None:
            self._start_from(self._carry)
            variant = "cold"
        elif self._accepted is not None and self.warm_start:
            self._shift.run()  # the last solution shifted, x0 written: in the solver's buffers
            variant = "warm"
        else:
            b["x0"][:] = initial_guess(self.nlp, x)
            if self._x0_slot is not None:
                b["x0"][self._x0_slot] = x * self._x0_scale
            b["lam_x0"][:] = b["lam_g0"][:] = 0.0
            variant = "cold"
        return self._finish(self.solver.solve(p, b["x0"], b["lam_x0"], b["lam_g0"], variant), x, p)

    def _finish(self, res, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The control of a solve (its iterate's, or the fallback's) and the step's record."""
        # 'fallback' is the last plan's control; a solver's own converged fallback (rti)
        # is 'extra["converged_fallback"]' and its status says so
        extra = (
            res.timings if not res.fallback else {**(res.timings or {}), "converged_fallback": True}
        )
        info = StepInfo(res.success, False, "", "", 0, res.solve_time, math.nan, None, extra, res)
        info.deadline_missed = res.solve_time > self.dt
        if res.success:
            # the solution stays in the solver's buffers; res copies it before the next solve
            u = self._adopt(res)
        elif res.outcome in ("max_iter", "max_time") and np.all(np.isfinite(res.w)):
            info.capped = True
            u = self._adopt(res)
        elif self._no_worse(res, x, p):
            u = self._adopt(res)
        else:
            info.fallback = True
            u = self._fallback(res, p)
        if self._accepted is not None:
            info.plan = partial(self._plan_of, self._accepted)
        self.last = info
        return u

    def _adopt(self, res) -> np.ndarray:
        """Make 'res' (in the solver's output buffers) the plan and the next warm start;
        its first control."""
        self._accepted, self._warm, self._since_plan = res, None, 0
        self._first_control.run()
        return self._u0.copy()

    def _start_from(self, w: np.ndarray) -> None:
        """The next solve's start: the primal point 'w' (of the last step) shifted by one
        interval, the initial state measured, zero multipliers."""
        b = self._b
        b["x"][:], b["lam_x"][:], b["lam_g"][:] = w, 0.0, 0.0
        self._shift.run()
        b["lam_x0"][:] = b["lam_g0"][:] = 0.0
        self._carry = None

    def violation(self, w: np.ndarray, p: np.ndarray) -> float:
        """V(w) = max(0, lbg - g(w, p), g(w, p) - ubg, lbw - w, w - ubw): the largest
        violation of the NLP's constraints and bounds at the scaled primal point 'w' for
        the parameters 'p' (the measured state among them)."""
        if not hasattr(self, "_g"):
            self._g = ca.Function("constraints", [self.nlp.w, self.nlp.p], [self.nlp.g])
        nlp = self.nlp
        g = np.array(self._g(w, p)).ravel()
        parts = (nlp.lbg - g, g - nlp.ubg, nlp.lbw - w, w - nlp.ubw)
        return float(max(0.0, *(np.max(v, initial=0.0) for v in parts)))

    def _shifted_plan(self, x: np.ndarray) -> np.ndarray:
        """The current plan's primal point shifted by one interval, x_0 the measured state."""
        out = self.nlp.shift_w @ self._plan_w()
        if self._x0_slot is not None:
            out[self._x0_slot] = x * self._x0_scale
        return out

    def _no_worse(self, res, x: np.ndarray, p: np.ndarray) -> bool:
        """Whether a failed solve's iterate is finite and violates the constraints at the
        current state no more than the shifted plan does (or there is no plan)."""
        if not np.all(np.isfinite(res.w)):
            return False
        if self._accepted is None:
            return True
        return self.violation(res.w, p) <= self.violation(self._shifted_plan(x), p)

    def _plan_of(self, res) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The plan of an accepted solve: times, states (N+1, nx), controls (N, nu)."""
        t, X, U = (np.array(v) for v in self.nlp.trajectory(res.w, res.p))
        return t.ravel(), X.T, U.T

    def _fallback(self, res, p: np.ndarray) -> np.ndarray:
        """The last accepted plan's control over the coming control period (sampled at its
        middle, held at the plan's end); its warm start is shifted on by one interval."""
        acc = self._accepted
        if acc is not None:
            self._since_plan += 1
            b, s = self._b, self.solver
            b["x"][:], b["lam_x"][:], b["lam_g"][:] = self._warm or (
                acc.w,
                acc.lam_x,
                s.to_solver(acc.lam_g),
            )
            self._shift.run()
            self._warm = (b["x0"].copy(), b["lam_x0"].copy(), b["lam_g0"].copy())
            b["x"][:], b["lam_x"][:], b["lam_g"][:] = self._warm
            t_plan = np.array(self.nlp.trajectory(acc.w, acc.p)[0]).ravel()
            tau = min((self._since_plan + 0.5) * self.dt / (t_plan[-1] - t_plan[0]), 1.0)
            return self._clip(np.array(self.nlp.control(acc.w, acc.p, tau)).ravel())
        return self._clip(self.prob.u_guess)

    # -- recovery ------------------------------------------------------------------------
    def _build_twin(self) -> MPC:
        """The soft twin of the OCP (recovery.soften) on the same transcription and solver,
        and the map between the variables the two share."""
        start = time.perf_counter()
        soft = soften(self.prob, self._recovery_weight)
        self._twin = MPC(soft, self.method, **self._twin_args)
        self._to_twin = slot_map(self.nlp, self._twin.nlp)
        self._twin_build_time = time.perf_counter() - start
        return self._twin

    def _try_build_twin(self) -> bool:
        """Build the twin at its first use; a solver that cannot take its structure (a
        LayoutError) turns recovery off with a warning, and the step goes on without it."""
        try:
            try:
                self._build_twin()
            except LayoutError:
                other = self._twin_args["solver"].unstructured()
                if other == self._twin_args["solver"]:
                    raise
                self._twin_args["solver"] = other
                self._build_twin()
        except LayoutError as err:
            warnings.warn(f"MPC recovery turned off: {err}", RuntimeWarning, stacklevel=3)
            self._check = None
            return False
        self._twin_built_now = True
        return True

    def _plan_w(self) -> np.ndarray | None:
        """The current plan's primal point (shifted on by fallback steps), if any."""
        if self._accepted is None:
            return None
        return self._warm[0] if self._warm is not None else self._accepted.w

    def _recovery_step(self, x: np.ndarray, t: float, params: dict | None) -> np.ndarray:
        """A step on the soft twin; the first one starts from the OCP's plan."""
        twin = self._twin
        if not self._recovering:
            self._recovering = True
            twin.reset()
            w = self._plan_w()
            if w is not None:
                ia, ib = self._to_twin
                carry = np.zeros(twin.nlp.nw)
                carry[ib] = w[ia]
                twin._carry = carry
        u = twin.step(x, t, params)
        self.last = info = twin.last
        info.mode = "recovery"
        if self._twin_built_now:
            info.extra["build_time"] = self._twin_build_time
            self._twin_built_now = False
        return u

    def _leave_recovery(self) -> None:
        """Back to the OCP: its next solve starts from the twin's plan."""
        self._recovering = False
        w = self._twin._plan_w()
        self._accepted, self._warm = None, None
        if w is not None:
            ia, ib = self._to_twin
            carry = np.zeros(self.nlp.nw)
            carry[ia] = w[ib]
            self._carry = carry

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(u, self.prob.u_lb), self.prob.u_ub)

    def margins(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """[ub - v, v - lb] for the path constraints h and the state and control bounds."""
        pr = self.prob
        pv = self._p[self._slices["p"]]
        r = pr.reference_samples(np.array([t]))[0] if pr.nr else np.zeros(0)
        h = np.array(pr.h(x, u, pv, t, r)).ravel()
        v = np.concatenate([h, x, u])
        lb = np.concatenate([pr.h_lb, pr.x_lb, pr.u_lb])
        ub = np.concatenate([pr.h_ub, pr.x_ub, pr.u_ub])
        m = np.concatenate([ub - v, v - lb])
        return m[np.isfinite(m)]

    @property
    def plan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The current plan (times, states (N+1, nx), controls (N, nu)), the soft twin's
        while recovering."""
        if self._recovering:
            return self._twin.plan
        return None if self._accepted is None else self._plan_of(self._accepted)


def _first_control(nlp: NLP, prob: CompiledOCP, buffers: dict) -> BufferedFunction:
    """u(t0) of the solution in the solver's output buffer, clipped into the control bounds:
    for held controls the scaled entries of w at u_0 (an index gather), for polynomial
    controls the basis at the first node."""
    control = nlp.control.expand() if nlp.control.is_a("MXFunction") else nlp.control
    w, p = ca.SX.sym("x", nlp.nw), ca.SX.sym("p", nlp.p.shape[0])
    u = ca.fmin(ca.fmax(control(w, p, 0.0), ca.DM(prob.u_lb)), ca.DM(prob.u_ub))
    fn = ca.Function("first_control", [w, p], [ca.densify(u)], ["x", "p"], ["u0"])
    return BufferedFunction(fn, buffers)
