"""The 'Solution' of a transcribed OCP: trajectories, solver statistics and a plot."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from nmpc.ocp.labels import component_groups, group_label, split_unit

from .nlp import NLP
from .outputs import output_path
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


#: resolution (dots per inch) of the files 'Solution.plot' writes
DPI = 110


@dataclass
class Solution:
    """An OCP solution. Arrays are (time, dimension): 'x[k]' is the state at 't[k]'.

    't, x' are the N+1 nodes, 'u' the N controls at the interval starts; 't_fine,
    x_fine, u_fine' the backend's dense trajectory (RK substeps, collocation points).
    'control(t)' evaluates the control exactly (held, or the backend's polynomial) and
    'state(t)' interpolates the dense states linearly. 'constraint_violation' is
    max(lbg - g, g - ubg, bound violations, 0) in the NLP's scaling. 'objective' is in the
    user's sense (the maximised value after 'ocp.maximize'). 'status' is the solver's own
    status, 'outcome' the same for every solver (solvers.OUTCOMES) and 'message' the
    solver's whole message; 'diagnosis' explains a failure where it can (the first NaN or
    inf, see nmpc.transcription.diagnose); 'refinement' lists the passes of an automatic
    mesh refinement (see nmpc.transcription.refine).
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
    diagnosis: str = ""
    refinement: list = field(default_factory=list, repr=False)

    @classmethod
    def from_result(
        cls,
        nlp: NLP,
        res: SolveResult,
        p: np.ndarray,
        build_time: float,
        solver: str = "ipopt",
        evaluated: dict | None = None,
        method: str | None = None,
    ) -> Solution:
        """The Solution of a solve; 'evaluated' holds the trajectories and the violation
        already computed ('solution_function' on the solver's buffers), else they are;
        'method' names the transcription (default: its repr)."""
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
            method=repr(nlp.method) if method is None else method,
            t=t.ravel(),
            x=x.T,
            u=u.T,
            t_fine=tf.ravel(),
            x_fine=xf.T,
            u_fine=uf.T,
            objective=pr.objective_sign * res.f,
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
        """u(t), exactly as the backend parameterises it (right-continuous at the nodes);
        shape (nu,) or (len(t), nu)."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        grid = self.nlp.method.grid
        tau = np.clip((ts - self.t[0]) / self.T, 0.0, 1.0)
        k = np.clip(np.searchsorted(grid, tau, side="right") - 1, 0, grid.size - 2)
        s = (tau - grid[k]) / (grid[k + 1] - grid[k])
        C = self.control_pieces()
        basis = np.polynomial.chebyshev.chebvander(2 * s - 1, C.shape[1] - 1)
        out = np.einsum("mj,mju->mu", basis, C[k])
        return out[0] if np.ndim(t) == 0 else out

    def control_pieces(self) -> np.ndarray:
        """The control on each interval as Chebyshev coefficients in its local time s,
        u_k(s) = sum_j C[k, j] T_j(2 s - 1), shape (N, n, nu) with n = the backend's control
        degree + 1: interpolated at n Chebyshev points inside the interval, so exact."""
        if "_pieces" not in self.__dict__:
            n = self.nlp.control_degree + 1
            sig = 0.5 - 0.5 * np.cos(np.pi * (np.arange(n) + 0.5) / n)
            f = self.nlp.interval_controls
            U = np.stack([np.array(f(self.result.w, self.p, si)).T for si in sig], axis=1)
            V = np.polynomial.chebyshev.chebvander(2 * sig - 1, n - 1)
            self.__dict__["_pieces"] = np.linalg.solve(V, U)  # (N, n, nu)
        return self.__dict__["_pieces"]

    def state(self, t) -> np.ndarray:
        """x(t) by linear interpolation of the dense trajectory."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        xf = self.x_fine
        out = np.stack([np.interp(ts, self.t_fine, xf[:, i]) for i in range(xf.shape[1])], axis=1)
        return out[0] if np.ndim(t) == 0 else out

    def _rows(self) -> list[tuple[str, str]]:
        """(label, text) of the headline numbers, with units."""
        flag = "success" if self.success else "FAILED"
        plural = "" if self.iterations == 1 else "s"
        nlp = self.nlp
        return [
            ("solver", self.solver),
            (
                "status",
                f"{self.status} ({self.outcome}, {flag}), {self.iterations} iteration{plural}",
            ),
            ("objective", f"{self.objective:.6g}"),
            ("horizon", f"T = {self.T:.4g} s, N = {len(self.t) - 1} intervals"),
            (
                "sizes",
                f"nx = {self.x.shape[1]}, nu = {self.u.shape[1]}; "
                f"NLP of {nlp.nw} variables, {nlp.ng} constraints",
            ),
            ("times", f"build {_ms(self.build_time)}, solve {_ms(self.solve_time)}"),
            ("violation", f"{self.constraint_violation:.2g} (largest, in the NLP's scaling)"),
        ]

    def __repr__(self) -> str:
        rows = [("method", self.method), *self._rows()]
        return f"Solution of {self.nlp.prob.name!r}\n" + _aligned(rows)

    def summary(self) -> str:
        """Aligned lines with units: method, status, objective, sizes, times, final state."""
        items = [_value_with_unit(n, v) for n, v in zip(self.state_names, self.x[-1], strict=True)]
        lines = [""]
        for item in items:
            if lines[-1] and len(lines[-1]) + len(item) > 70:
                lines.append("")
            lines[-1] += (", " if lines[-1] else "") + item
        lines = [line + "," for line in lines[:-1]] + lines[-1:]
        rows = [("method", self.method), *self._rows(), ("final state", lines[0])]
        rows += [("", line) for line in lines[1:]]
        if self.refinement:
            r = self.refinement[-1]
            rows.append(
                (
                    "refinement",
                    f"{len(self.refinement)} passes, {r.intervals} "
                    f"intervals, max error estimate {r.max_error:.2e}",
                )
            )
        if self.diagnosis:
            rows.append(("diagnosis", self.diagnosis))
        if not self.success and self.message:
            rows.append(("message", self.message))
        return _aligned(rows)

    def save(self, path: str | Path) -> None:
        """Write the trajectories and the summary: '.npz' (arrays) or '.json' (the suffix
        picks the format; a missing directory is created)."""
        path = output_path(path, "path", (".npz", ".json"))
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
        if path.suffix.lower() == ".json":
            plain = {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in data.items()}
            path.write_text(json.dumps(plain, indent=1))
        else:
            with path.open("wb") as fh:  # a file, so that numpy adds no '.npz' of its own
                np.savez_compressed(fh, **{k: np.asarray(v) for k, v in data.items()})

    def plot(self, path: str | None = None, title: str | None = None):
        """States and controls against their bounds in a compact grid; saved to 'path' if given.

        Components are drawn by name; with more than six of them, runs that share a unit
        ('px [m]', 'py [m]', ...) share a panel (up to 3 states or 4 controls), so the
        quadrotor's 16 components fill 5 panels in 2 columns. Lines are the backend's dense
        trajectory, dots the nodes, dashed lines the bounds.
        """
        import matplotlib

        if path is not None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        pr = self.nlp.prob
        nx, nu = self.x.shape[1], self.u.shape[1]
        grouped = nx + nu > 6
        panels = [("x", g) for g in component_groups(self.state_names, grouped, 3)]
        panels += [("u", g) for g in component_groups(self.control_names, grouped, 4)]
        ncols = 1 if len(panels) <= 3 else 2
        nrows = -(-len(panels) // ncols)
        fig, axes = plt.subplots(
            nrows,
            ncols,
            figsize=(7 if ncols == 1 else 11, 0.7 + 1.9 * nrows),
            sharex=True,
            squeeze=False,
            layout="constrained",
        )
        tc = np.linspace(self.t[0], self.t[-1], 20 * len(self.t))
        uc = self.control(tc).reshape(len(tc), nu)
        for ax, (kind, idx) in zip(axes.ravel(), panels, strict=False):
            names = self.state_names if kind == "x" else self.control_names
            lb, ub = (pr.x_lb, pr.x_ub) if kind == "x" else (pr.u_lb, pr.u_ub)
            for j, i in enumerate(idx):
                color = f"C{j}" if len(idx) > 1 else ("C0" if kind == "x" else "C3")
                label = split_unit(names[i])[0]
                if kind == "x":
                    ax.plot(self.t_fine, self.x_fine[:, i], "-", lw=1.2, color=color, label=label)
                    ax.plot(self.t, self.x[:, i], ".", ms=3, color=color)
                else:
                    ax.plot(tc, uc[:, i], "-", lw=1.2, color=color, label=label)
                _bounds(ax, lb[i], ub[i])
            ax.set_ylabel(group_label([names[i] for i in idx]))
            if len(idx) > 1:
                ax.legend(fontsize=7, ncols=len(idx), loc="best")
            ax.grid(True, alpha=0.3)
        for ax in axes.ravel()[len(panels) :]:
            ax.set_visible(False)
        for col in range(ncols):
            last = max(r for r in range(nrows) if r * ncols + col < len(panels))
            axes[last, col].set_xlabel("t [s]")
            axes[last, col].xaxis.set_tick_params(labelbottom=True)
        fig.suptitle(title or f"{pr.name}: {self.method}, J = {self.objective:.4g}", fontsize=10)
        if path is not None:
            fig.savefig(path, dpi=DPI)
            plt.close(fig)
        return fig


def _bounds(ax, lo: float, hi: float) -> None:
    for b in (lo, hi):
        if np.isfinite(b):
            ax.axhline(b, color="k", ls="--", lw=0.7, alpha=0.6)


def _ms(seconds: float) -> str:
    """A duration in milliseconds, 3 significant digits."""
    return f"{seconds * 1e3:.3g} ms"


def _value_with_unit(name: str, value: float) -> str:
    """'theta = 3.142 rad' for the component 'theta [rad]' (|value| < 1e-10 shows as 0)."""
    base, unit = split_unit(name)
    return f"{base} = {value if abs(value) >= 1e-10 else 0.0:.4g}" + (f" {unit}" if unit else "")


def _aligned(rows: list[tuple[str, str]]) -> str:
    """Rows of (label, text) with the texts in one column."""
    width = max(len(label) for label, _ in rows)
    return "\n".join(f"{label:<{width}}  {text}" for label, text in rows)
