"""Receding-horizon control on any transcription.

Each step solves the OCP from the measured state x(t) = x,

    min  J(x(.), u(.))  over [t, t + T]  s.t. the OCP's constraints,

applies the first control and keeps the plan. The NLP and the Ipopt solver are built once;
a step only writes the parameter vector (t0, x0, the reference window sampled on the
backend's own grid, model parameters), shifts the previous primal-dual solution by one
interval (a sparse matrix product) and calls the solver.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from nmpc.ocp.problem import OCP, CompiledOCP
from nmpc.transcription import get_method
from nmpc.transcription.guess import initial_guess
from nmpc.transcription.ipopt import IpoptSolver
from nmpc.transcription.nlp import check_state, nlp_parameters

from .controller import Controller, StepInfo
from .lqr import discrete_lqr, linearize

#: Ipopt options for starting from a shifted primal-dual solution.
WARM_START_OPTIONS = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "mu_strategy": "adaptive",
}


class MPC(Controller):
    """Model predictive control of ``ocp`` (whose initial state must be parametric).

    ``method`` is any transcription (name, class or instance); ``N`` intervals of ``dt``
    seconds (the horizon becomes N dt) or the OCP's own horizon. ``terminal_cost='lqr'``
    adds (x - x_ref)' P (x - x_ref) with P from the discrete algebraic Riccati equation of
    the sampled linearisation at ``target = (x_ref, u_ref)``, the cost-to-go of the
    unconstrained problem there (a control Lyapunov function); ``terminal_set=alpha`` adds
    the terminal constraint (x_N - x_ref)' P (x_N - x_ref) <= alpha. ``max_iter`` and
    ``max_time`` (seconds of wall time) cap each solve. When a solve fails, the controller
    applies the next control of the last accepted plan (``fallback``) and flags the step;
    without any plan yet it applies the returned iterate's first control if finite, else
    the control guess.
    """

    shifts_by_interval = True

    def __init__(
        self,
        ocp: OCP | CompiledOCP,
        method="multiple_shooting",
        N: int | None = None,
        dt: float | None = None,
        *,
        params: dict | None = None,
        options: dict | None = None,
        warm_start: bool = True,
        terminal_cost: str | None = None,
        target: tuple | None = None,
        terminal_set: float | None = None,
        max_iter: int | None = None,
        max_time: float | None = None,
        verbose: bool = False,
        **method_options,
    ) -> None:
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
        if N is not None:
            method_options["N"] = N
        self.method = get_method(method, **method_options).for_mpc()
        if dt is not None:
            if not dt > 0:
                raise ValueError(f"dt must be positive, got {dt}")
            if "grid" in method_options or getattr(self.method, "_grid", None) is not None:
                raise ValueError("give dt for a uniform grid, or a grid and the OCP's horizon")
            prob = dataclasses.replace(prob, time=self.method.N * float(dt))
        self.params = dict(params or {})
        if terminal_cost is not None or terminal_set is not None:
            prob, self.P = self._terminal_ingredients(prob, terminal_cost, target, terminal_set)
        self.prob = prob
        self.nlp = self.method.transcribe(prob)
        opts = dict(options or {})
        if max_iter is not None:
            opts["max_iter"] = int(max_iter)
        if max_time is not None:
            opts["max_wall_time"] = float(max_time)
        self.warm_start = warm_start
        if warm_start:
            opts = {**WARM_START_OPTIONS, **opts}
        self.solver = IpoptSolver(self.nlp, opts, verbose)
        self.nx, self.nu = prob.nx, prob.nu
        grid = self.method.grid
        self.T = float(prob.time.guess if prob.free_final_time else prob.time)
        self.dt = float(grid[1] - grid[0]) * self.T
        self._p = nlp_parameters(self.nlp, np.zeros(prob.nx), self.params, 0.0)
        self._slices = self.nlp.param_slices
        self._x0_slot = next(
            (s.index for s in self.nlp.w_slots if s.kind == "x" and s.tau == 0.0), None
        )
        self.reset()

    # -- set-up --------------------------------------------------------------------------
    def _terminal_ingredients(self, prob, kind, target, alpha):
        if kind not in (None, "lqr"):
            raise ValueError(f"terminal_cost must be None or 'lqr', got {kind!r}")
        if target is None:
            raise ValueError("terminal ingredients need target=(x_ref, u_ref)")
        x_ref = check_state(target[0], prob.nx, "target state")
        u_ref = check_state(target[1], prob.nu, "target control")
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

    def reset(self) -> None:
        self._w = self._lam_x = self._lam_g = None
        self._plan = None
        self._plan_wp: tuple | None = None
        self._since_plan = 0
        self.last = StepInfo()

    # -- the step ------------------------------------------------------------------------
    def parameters(self, x: np.ndarray, t: float, params: dict | None = None) -> np.ndarray:
        """The NLP parameter vector for measured state x at time t."""
        p = self._p.copy()
        p[self._slices["t0"]] = t
        p[self._slices["x0"]] = x
        if params:
            p[self._slices["p"]] = self.prob.parameter_vector({**self.params, **params})
        if self.prob.nr:
            times = t + self.T * self.nlp.reference_taus
            p[self._slices["r"]] = self.prob.reference_samples(times).ravel()
        return p

    def step(self, x: np.ndarray, t: float = 0.0, params: dict | None = None) -> np.ndarray:
        """Solve from the measured state ``x`` at time ``t``; return the first control."""
        x = check_state(x, self.nx, "measured state")
        p = self.parameters(x, float(t), params)
        nlp = self.nlp
        if self.warm_start and self._w is not None:
            w0 = nlp.shift_w @ self._w
            lam_x, lam_g = nlp.shift_w @ self._lam_x, nlp.shift_g @ self._lam_g
        else:
            w0, lam_x, lam_g = initial_guess(nlp, x), None, None
        if self._x0_slot is not None:
            w0[self._x0_slot] = x / nlp.x_scale
        res = self.solver.solve(p, w0, lam_x, lam_g)
        info = StepInfo(
            success=res.success,
            status=res.status,
            iterations=res.iterations,
            solve_time=res.solve_time,
            cost=res.f,
        )
        if res.success:
            self._w, self._lam_x, self._lam_g = res.w, res.lam_x, res.lam_g
            t_plan, X, U = (np.array(v) for v in nlp.trajectory(res.w, p))
            self._plan = (t_plan.ravel(), X.T, U.T)
            self._plan_wp, self._since_plan = (res.w, p), 0
            u = U[:, 0]
        else:
            info.fallback = True
            u = self._fallback(res, p)
        if self._plan is not None:
            info.plan_t, info.plan_x, info.plan_u = self._plan
        self.last = info
        return np.clip(np.asarray(u, float).ravel(), self.prob.u_lb, self.prob.u_ub)

    def _fallback(self, res, p: np.ndarray) -> np.ndarray:
        """The last accepted plan's control over the coming control period (sampled at its
        middle, held at the plan's end); its warm start is shifted on by one interval."""
        if self._plan_wp is not None:
            self._since_plan += 1
            self._w = self.nlp.shift_w @ self._w
            self._lam_x = self.nlp.shift_w @ self._lam_x
            self._lam_g = self.nlp.shift_g @ self._lam_g
            t_plan = self._plan[0]
            tau = min((self._since_plan + 0.5) * self.dt / (t_plan[-1] - t_plan[0]), 1.0)
            return np.array(self.nlp.control(*self._plan_wp, tau)).ravel()
        if np.all(np.isfinite(res.w)):
            U = np.array(self.nlp.trajectory(res.w, p)[2])
            if np.all(np.isfinite(U[:, 0])):
                return U[:, 0]
        return self.prob.u_guess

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
        """The last accepted plan (times, states (N+1, nx), controls (N, nu))."""
        return self._plan
