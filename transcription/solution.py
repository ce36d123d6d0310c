"""The 'Solution' of a transcribed OCP: trajectories, solver statistics and a plot."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .nlp import NLP
from .solvers import SolveResult


def solution_function(nlp: NLP) -> ca.Function:
    """(x, p, g, lbx, ubx, lbg, ubg) -> the node and dense trajectories of a solution x and
    its largest bound or constraint violation max(lbg - g, g - ubg, lbx - x, x - ubx, 0)
    (g and its bounds in any one row order): everything a Solution computes, in one call."""
    w, P = ca.MX.sym("x", nlp.nw), ca.MX.sym("p", nlp.p.shape[0])
    g, lbg, ubg = (ca.MX.sym(n, nlp.ng) for n in ("g", "lbg", "ubg"))
    lbx, ubx = ca.MX.sym("lbx", nlp.nw), ca.MX.sym("ubx", nlp.nw)
    t, x, u = nlp.trajectory(w, P)
    tf, xf, uf = nlp.fine(w, P)
    viol = ca.mmax(ca.vertcat(0, lbg - g, g - ubg, lbx - w, w - ubx))
    fn = ca.Function(
        "solution",
        [w, P, g, lbx, ubx, lbg, ubg],
        [ca.densify(v) for v in (t, x, u, tf, xf, uf, viol)],
        ["x", "p", "g", "lbx", "ubx", "lbg", "ubg"],
        ["t", "x_nodes", "u", "t_fine", "x_fine", "u_fine", "violation"],
    )
    try:
        return fn.expand()
    except RuntimeError:  # a function that has no SX form
        return fn


def constraint_violation(nlp: NLP, w: np.ndarray, g: np.ndarray) -> float:
    """max(lbg - g, g - ubg, lbw - w, w - ubw, 0): the largest bound or constraint violation."""
    if not np.all(np.isfinite(w)):
        return float("inf")
    parts = [np.zeros(1), nlp.lbg - g, g - nlp.ubg, nlp.lbw - w, w - nlp.ubw]
    return float(np.max(np.concatenate([np.nan_to_num(p, nan=0.0, neginf=0.0) for p in parts])))


@dataclass
class Solution:
    """An OCP solution. Arrays are (time, dimension): 'x[k]' is the state at 't[k]'.

    't, x' are the N+1 nodes, 'u' the N controls at the interval starts; 't_fine,
    x_fine, u_fine' the backend's dense trajectory (RK substeps, collocation points).
    'control(t)' evaluates the control exactly (held, or the backend's polynomial) and
    'state(t)' interpolates the dense states linearly. 'constraint_violation' is
    max(lbg - g, g - ubg, bound violations, 0) in the NLP's scaling. 'status' is the
    solver's own status, 'outcome' the same for every solver (solvers.OUTCOMES) and
    'message' the solver's whole message.
    """

    method: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    t_fine: np.ndarray
    x_fine: np.ndarray
    u_fine: np.ndarray
    objective: float
    success: bool
    status: str
    outcome: str
    message: str
    solver: str
    iterations: int
    solve_time: float
    build_time: float
    constraint_violation: float
    T: float
    state_names: list[str]
    control_names: list[str]
    nlp: NLP = field(repr=False)
    result: SolveResult = field(repr=False)
    p: np.ndarray = field(repr=False)

    @classmethod
    def from_result(
        cls,
        nlp: NLP,
        res: SolveResult,
        p: np.ndarray,
        build_time: float,
        solver: str = "ipopt",
        evaluated: dict | None = None,
    ) -> Solution:
        """The Solution of a solve; 'evaluated' holds the trajectories and the violation
        already computed ('solution_function' on the solver's buffers), else they are."""
        pr = nlp.prob
        viol = None
        if evaluated is not None and np.all(np.isfinite(res.w)):
            t, x, u, tf, xf, uf = (
                evaluated[k].T.copy() for k in ("t", "x_nodes", "u", "t_fine", "x_fine", "u_fine")
            )
            viol = float(evaluated["violation"][0])
        elif np.all(np.isfinite(res.w)):
            t, x, u = (np.array(v) for v in nlp.trajectory(res.w, p))
            tf, xf, uf = (np.array(v) for v in nlp.fine(res.w, p))
        else:
            n = len(nlp.method.grid)
            t = np.full((1, n), np.nan)
            x, u = np.full((pr.nx, n), np.nan), np.full((pr.nu, n - 1), np.nan)
            tf, xf, uf = t, x, np.full((pr.nu, n), np.nan)
        T = float(t.ravel()[-1] - t.ravel()[0])
        return cls(
            method=repr(nlp.method),
            t=t.ravel(),
            x=x.T,
            u=u.T,
            t_fine=tf.ravel(),
            x_fine=xf.T,
            u_fine=uf.T,
            objective=res.f,
            success=res.success,
            status=res.status,
            outcome=res.outcome,
            message=res.message,
            solver=solver,
            iterations=res.iterations,
            solve_time=res.solve_time,
            build_time=build_time,
            constraint_violation=constraint_violation(nlp, res.w, res.g) if viol is None else viol,
            T=T,
            state_names=pr.state_names,
            control_names=pr.control_names,
            nlp=nlp,
            result=res,
            p=p,
        )

    @property
    def t_tau(self) -> np.ndarray:
        """The node times normalised to [0, 1]."""
        return (self.t - self.t[0]) / self.T

    def control(self, t) -> np.ndarray:
        """u(t), exactly as the backend parameterises it; shape (nu,) or (len(t), nu)."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        tau = np.clip((ts - self.t[0]) / self.T, 0.0, 1.0)
        f = self.nlp.control.map(ts.size)
        out = np.array(f(self.result.w, self.p, tau.reshape(1, -1))).T
        return out[0] if np.ndim(t) == 0 else out

    def state(self, t) -> np.ndarray:
        """x(t) by linear interpolation of the dense trajectory."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        xf = self.x_fine
        out = np.stack([np.interp(ts, self.t_fine, xf[:, i]) for i in range(xf.shape[1])], axis=1)
        return out[0] if np.ndim(t) == 0 else out

    def summary(self) -> str:
        """A one-screen summary."""
        flag = "success" if self.success else "FAILED"
        lines = [
            f"method      {self.method}",
            f"solver      {self.solver}",
            f"status      {self.status} ({self.outcome}, {flag})",
            f"objective   {self.objective:.6g}",
            f"final time  {self.T:.6g} s",
            f"iterations  {self.iterations}",
            f"build time  {self.build_time * 1e3:.1f} ms",
            f"solve time  {self.solve_time * 1e3:.1f} ms",
            f"max constraint violation {self.constraint_violation:.2e}",
            "final state " + np.array2string(self.x[-1], precision=4, suppress_small=True),
        ]
        return "\n".join(lines)

    def save(self, path: str | Path) -> None:
        """Write the trajectories and the summary: '.npz' (arrays) or '.json'."""
        path = Path(path)
        data = {
            "method": self.method,
            "solver": self.solver,
            "status": self.status,
            "outcome": self.outcome,
            "message": self.message,
            "success": self.success,
            "objective": self.objective,
            "iterations": self.iterations,
            "T": self.T,
            "solve_time": self.solve_time,
            "build_time": self.build_time,
            "constraint_violation": self.constraint_violation,
            "state_names": list(self.state_names),
            "control_names": list(self.control_names),
            "t": self.t,
            "x": self.x,
            "u": self.u,
            "t_fine": self.t_fine,
            "x_fine": self.x_fine,
            "u_fine": self.u_fine,
        }
        if path.suffix == ".json":
            plain = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in data.items()}
            path.write_text(json.dumps(plain, indent=1))
        elif path.suffix == ".npz":
            np.savez_compressed(path, **{k: np.asarray(v) for k, v in data.items()})
        else:
            raise ValueError(f"a solution is saved as .npz or .json, got {str(path)!r}")

    def plot(self, path: str | None = None, title: str | None = None):
        """States and controls with their bounds; saved to 'path' if given (no display)."""
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        pr = self.nlp.prob
        nx, nu = self.x.shape[1], self.u.shape[1]
        fig, axes = plt.subplots(nx + nu, 1, figsize=(7, 1.6 * (nx + nu) + 0.8), sharex=True)
        axes = np.atleast_1d(axes)
        for i in range(nx):
            ax = axes[i]
            ax.plot(self.t_fine, self.x_fine[:, i], "-", lw=1.2)
            ax.plot(self.t, self.x[:, i], ".", ms=3)
            _bounds(ax, pr.x_lb[i], pr.x_ub[i])
            ax.set_ylabel(self.state_names[i])
        tc = np.linspace(self.t[0], self.t[-1], 20 * len(self.t))
        uc = self.control(tc).reshape(len(tc), nu)
        for i in range(nu):
            ax = axes[nx + i]
            ax.plot(tc, uc[:, i], "-", lw=1.2, color="C3")
            _bounds(ax, pr.u_lb[i], pr.u_ub[i])
            ax.set_ylabel(self.control_names[i])
        axes[-1].set_xlabel("t [s]")
        fig.suptitle(title or f"{pr.name}: {self.method}, J = {self.objective:.4g}", fontsize=9)
        fig.tight_layout()
        if path is not None:
            fig.savefig(path, dpi=110)
            plt.close(fig)
        return fig


def _bounds(ax, lo: float, hi: float) -> None:
    for b in (lo, hi):
        if np.isfinite(b):
            ax.axhline(b, color="k", ls="--", lw=0.7, alpha=0.6)
