"""The record of a closed-loop run."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class Summary(dict):
    """The headline numbers of a 'Trace' (times in s); str() prints them aligned, in ms."""

    def __str__(self) -> str:
        def ms(key: str) -> str:
            return f"{1e3 * self[key]:.3g} ms"

        return _aligned(
            [
                ("steps", f"{self['steps']}"),
                (
                    "solve time",
                    f"median {ms('solve_time_median')}, p95 {ms('solve_time_p95')}, "
                    f"max {ms('solve_time_max')}",
                ),
                ("overhead", f"median {ms('overhead_median')} per step outside the solver"),
            ]
            + (
                [("feedback", f"median {ms('feedback_time_median')} (measurement to control)")]
                if np.isfinite(self.get("feedback_time_median", np.nan))
                else []
            )
            + [
                ("iterations", f"median {self['iterations_median']:.3g}"),
                (
                    "failures",
                    f"{self['failed_steps']} failed, {self['fallback_steps']} fallback steps",
                ),
                ("violation", f"max {self['max_violation']:.3g}"),
            ]
            + ([("failure", str(self["failure"]))] if self.get("failure") else [])
        )


def _aligned(rows: list[tuple[str, str]]) -> str:
    """Rows of (label, text) with the texts in one column 12 characters in."""
    return "\n".join(f"{label:<10}  {text}" for label, text in rows)


@dataclass
class Trace:
    """A closed loop of K steps. Arrays are (time, dimension).

    ``t, x``: the K+1 measured times and states; ``u``: the K applied controls;
    ``ref``: the reference at each t (K+1, nr) when the controller tracks one;
    ``plans``: the predicted state trajectories (K, N+1, nx) and ``plan_t`` their times;
    per step: ``solve_time`` (solver wall time), ``step_time`` (the whole ``step`` call),
    'feedback_time' (a split solver's feedback phase, the latency from the measurement to
    the control; NaN for solvers that do not split),
    ``iterations``, ``success``, ``fallback`` (the controller applied a fallback),
    ``status``, ``cost`` (the NLP objective); ``margins`` (K+1, nh): the constraint
    margins ub - h and h - lb stacked, negative where violated. 'x_true': the plant's
    noise-free states (K+1, nx); with an estimator, 'x_hat' and 'x_std': the estimates
    z = [x; d] and their standard deviations (K+1, nz), 'estimate_time' per update (K+1);
    'failure': why the run stopped early ('' if it did not).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    ref: np.ndarray | None = None
    plans: np.ndarray | None = None
    plan_t: np.ndarray | None = None
    solve_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    step_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    feedback_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    iterations: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    success: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    fallback: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    status: list[str] = field(default_factory=list)
    cost: np.ndarray = field(default_factory=lambda: np.zeros(0))
    margins: np.ndarray | None = None
    state_names: list[str] = field(default_factory=list)
    control_names: list[str] = field(default_factory=list)
    u_lb: np.ndarray | None = None
    u_ub: np.ndarray | None = None
    x_true: np.ndarray | None = None
    x_hat: np.ndarray | None = None
    x_std: np.ndarray | None = None
    estimate_time: np.ndarray | None = None
    failure: str = ""

    @property
    def steps(self) -> int:
        return len(self.u)

    @property
    def overhead(self) -> np.ndarray:
        """Time per step spent outside the solver (Python, parameter set-up, shifting)."""
        return self.step_time - self.solve_time

    def window(self, start: float = 0.0) -> np.ndarray:
        """The samples at t >= start, or all of them if the run ended before 'start'."""
        return self.t >= (start if start < self.t[-1] else self.t[0]) - 1e-9

    def tracking_rmse(
        self, components: slice | list[int] | None = None, start: float = 0.0
    ) -> float:
        """sqrt(mean ||x_i - ref_i||^2) over t_i >= start (see 'window') on the given state
        components, of the true states where the plant reports them (else the measured)."""
        if self.ref is None:
            raise ValueError("this trace has no reference")
        idx = slice(None) if components is None else components
        sel = self.window(start)
        x = self.x if self.x_true is None else self.x_true
        return _rmse(x[sel][:, idx] - self.ref[sel][:, idx])

    def estimation_rmse(
        self, components: slice | list[int] | None = None, start: float = 0.0
    ) -> float:
        """sqrt(mean ||xhat_i - x_i||^2) over t_i >= start of the estimated against the true
        states, on the given state components."""
        if self.x_hat is None or self.x_true is None:
            raise ValueError("this trace has no state estimates")
        idx = slice(None) if components is None else components
        sel = self.window(start)
        nx = self.x_true.shape[1]
        return _rmse(self.x_hat[sel, :nx][:, idx] - self.x_true[sel][:, idx])

    def max_violation(self) -> float:
        """The largest constraint violation over the run (0 if none)."""
        if self.margins is None or self.margins.size == 0:
            return 0.0
        return float(max(0.0, -np.min(self.margins)))

    def summary(self) -> Summary:
        """Headline numbers: solve time median/p95/max, iterations, failures, violation.

        A dict of numbers in SI units (seconds); printed, aligned lines with units.
        """
        st = self.solve_time
        return Summary(
            steps=self.steps,
            solve_time_median=float(np.median(st)) if st.size else float("nan"),
            solve_time_p95=float(np.percentile(st, 95)) if st.size else float("nan"),
            solve_time_max=float(np.max(st)) if st.size else float("nan"),
            overhead_median=float(np.median(self.overhead)) if st.size else float("nan"),
            feedback_time_median=_finite_median(self.feedback_time),
            iterations_median=float(np.median(self.iterations)) if st.size else float("nan"),
            failed_steps=int(np.sum(~self.success)),
            fallback_steps=int(np.sum(self.fallback)),
            max_violation=self.max_violation(),
            failure=self.failure,
        )

    def __repr__(self) -> str:
        nx, nu = np.shape(self.x)[-1], np.shape(self.u)[-1]
        head = f"Trace over t = {self.t[0]:.4g} .. {self.t[-1]:.4g} s"
        text = f"{head}, nx = {nx}, nu = {nu}\n{self.summary()}"
        if self.ref is None:
            return text
        nr = self.ref.shape[1]
        rmse = self.tracking_rmse(slice(0, nr))
        return text + "\n" + _aligned([("tracking", f"RMSE {rmse:.3g} over states 0..{nr - 1}")])

    def save(self, path: str | Path) -> None:
        """Save to .npz (everything) or .csv (t, x, u, per-step statistics)."""
        path = Path(path)
        if path.suffix == ".csv":
            with path.open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(
                    [
                        "t",
                        *self.state_names,
                        *self.control_names,
                        "solve_time",
                        "iterations",
                        "success",
                        "fallback",
                        "status",
                    ]
                )
                for i in range(len(self.t)):
                    row = [self.t[i], *self.x[i]]
                    if i < self.steps:
                        row += [
                            *self.u[i],
                            self.solve_time[i],
                            self.iterations[i],
                            int(self.success[i]),
                            int(self.fallback[i]),
                            self.status[i],
                        ]
                    w.writerow(row)
            return
        arrays = {k: v for k, v in self.__dict__.items() if v is not None}
        arrays["status"] = np.array(self.status)
        np.savez_compressed(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> Trace:
        """Load a trace saved as .npz."""
        with np.load(path, allow_pickle=False) as data:
            kw = {k: data[k] for k in data.files}
        kw["status"] = [str(s) for s in kw["status"]]
        kw["failure"] = str(kw.get("failure", ""))
        for k in ("state_names", "control_names"):
            kw[k] = [str(s) for s in kw.get(k, [])]
        return cls(**kw)


def _finite_median(v: np.ndarray) -> float:
    """The median of the finite entries (NaN if there are none)."""
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else float("nan")


def _rmse(e: np.ndarray) -> float:
    """sqrt(mean over rows of the squared row norms)."""
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
