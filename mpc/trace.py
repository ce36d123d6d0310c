"""The record of a closed-loop run."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nmpc.ocp.validate import given, integer, real

from ..transcription.outputs import output_path, write_atomic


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
                    f"{self['failed_steps']} failed, {self['fallback_steps']} fallback, "
                    f"{self['capped_steps']} capped, {self['recovery_steps']} recovery steps",
                ),
                ("deadline", deadline_text(self)),
                ("violation", f"max {self['max_violation']:.3g}"),
            ]
            + ([("failure", str(self["failure"]))] if self.get("failure") else [])
        )


def deadline_text(s: dict) -> str:
    """'N of K steps missed the period (P ms)' from a summary."""
    period = s.get("period")
    of = "" if period is None else f" of {1e3 * period:.3g} ms"
    return f"{s['deadline_misses']} steps missed the control period{of}"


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
    ``status``, ``cost`` (the NLP objective), ``capped`` (the solve hit its iteration or
    time cap and its iterate was applied), ``recovery`` (the soft twin was solved, see
    MPC), ``deadline_missed`` (the solve took longer than ``period``, the control period
    in s); ``margins`` (K+1, nh): the constraint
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
    capped: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    recovery: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    deadline_missed: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    period: float | None = None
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
        components (of the first m that the reference gives), of the true states where the
        plant reports them (else the measured)."""
        if self.ref is None:
            raise ValueError("this trace has no reference")
        x = self.x if self.x_true is None else self.x_true
        r = self.ref
        if r.ndim != 2 or r.shape[0] != x.shape[0] or r.shape[1] > x.shape[1]:
            raise ValueError(
                f"the reference has shape {r.shape}; it must be ({x.shape[0]}, m), one row per "
                f"time and a column for each of the first m <= {x.shape[1]} states"
            )
        idx = _components(components, r.shape[1])
        sel = self.window(real(start, "start"))
        return _rmse(x[sel][:, idx] - self.ref[sel][:, idx])

    def estimation_rmse(
        self, components: slice | list[int] | None = None, start: float = 0.0
    ) -> float:
        """sqrt(mean ||xhat_i - x_i||^2) over t_i >= start of the estimated against the true
        states, on the given state components."""
        if self.x_hat is None or self.x_true is None:
            raise ValueError("this trace has no state estimates")
        idx = _components(components, self.x_true.shape[1])
        sel = self.window(real(start, "start"))
        nx = self.x_true.shape[1]
        return _rmse(self.x_hat[sel, :nx][:, idx] - self.x_true[sel][:, idx])

    def max_violation(self) -> float:
        """The largest constraint violation over the run (0 if none)."""
        if self.margins is None or self.margins.size == 0:
            return 0.0
        return float(max(0.0, -np.min(self.margins)))

    def summary(self) -> Summary:
        """Headline numbers: solve time median/p95/max, iterations, failures (failed: not
        converged and not capped; fallback, capped and recovery steps), deadline misses,
        violation.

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
            failed_steps=self.failed_steps(),
            fallback_steps=int(np.sum(self.fallback)),
            capped_steps=int(np.sum(self._flags("capped"))),
            recovery_steps=int(np.sum(self._flags("recovery"))),
            deadline_misses=int(np.sum(self._flags("deadline_missed"))),
            period=self.period,
            max_violation=self.max_violation(),
            failure=self.failure,
        )

    def failed_steps(self) -> int:
        """The steps whose solve neither converged nor was capped (see 'capped')."""
        ok = np.asarray(self.success, dtype=bool)
        capped = np.asarray(self.capped, dtype=bool)
        return int(np.sum(~ok & ~capped) if capped.size == ok.size else np.sum(~ok))

    def _flags(self, name: str) -> np.ndarray:
        """A per-step flag array, all False where the trace does not record it."""
        v = np.asarray(getattr(self, name), dtype=bool)
        return v if v.size == self.steps else np.zeros(self.steps, dtype=bool)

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
        """Write every field to 'path': '.npz' (NumPy arrays) or '.csv' (one row per sample,
        see 'write_csv'); the suffix picks the format, any other is a ValueError. A missing
        directory is created; the file is written whole (temporary file and rename)."""
        path = output_path(path, "path", TRACE_FORMATS)
        if path.suffix.lower() == ".csv":
            write_atomic(path, lambda tmp: write_csv(self, tmp))
            return
        arrays = {k: v for k, v in self.__dict__.items() if v is not None}
        arrays["status"] = np.array(self.status, dtype=str)
        for k in ("state_names", "control_names"):
            arrays[k] = np.array(arrays[k], dtype=str)

        def write(tmp: Path) -> None:
            with tmp.open("wb") as fh:
                np.savez_compressed(fh, **arrays)

        write_atomic(path, write)

    @classmethod
    def load(cls, path: str | Path) -> Trace:
        """Read a trace that 'save' wrote, as .npz or .csv."""
        path = Path(path)
        if path.suffix.lower() not in TRACE_FORMATS:
            raise ValueError(
                f"path must end in one of {TRACE_FORMATS} (the suffix picks the format), "
                f"got {str(path)!r}"
            )
        if path.suffix.lower() == ".csv":
            return cls(**read_csv(path))
        with np.load(path, allow_pickle=False) as data:
            kw = {k: data[k] for k in data.files}
        kw["status"] = [str(s) for s in kw["status"]]
        kw["failure"] = str(kw.get("failure", ""))
        if "period" in kw:
            kw["period"] = float(kw["period"])
        for k in ("state_names", "control_names"):
            kw[k] = [str(s) for s in kw.get(k, [])]
        return cls(**kw)


#: the formats of 'Trace.save' and 'Trace.load', by suffix
TRACE_FORMATS = (".npz", ".csv")
#: the fields with a row per sample (K + 1) and per step (K), in the CSV's column order
SAMPLE_FIELDS = ("t", "x", "x_true", "ref", "margins", "x_hat", "x_std", "estimate_time")
STEP_FIELDS = (
    "u",
    "solve_time",
    "step_time",
    "feedback_time",
    "iterations",
    "success",
    "fallback",
    "status",
    "cost",
    "capped",
    "recovery",
    "deadline_missed",
    "plans",
    "plan_t",
)
#: the per-step fields that hold booleans (0 and 1 in the CSV)
BOOL_FIELDS = ("success", "fallback", "capped", "recovery", "deadline_missed")
_CSV_MAGIC = "# nmpc trace "


def _labels(name: str, shape: tuple[int, ...], names: list[str]) -> list[str]:
    """Column labels of a field whose rows have 'shape': the state or control names for x
    and u, else name[i] (name[i][j] for the plans)."""
    if not shape:
        return [name]
    if len(names) == int(np.prod(shape)):
        return list(names)
    return [name + "".join(f"[{i}]" for i in idx) for idx in np.ndindex(*shape)]


def _cell(v) -> str:
    if isinstance(v, (str, np.str_)):
        return str(v)
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))  # shortest round trip: nan, inf and -inf included


def write_csv(trace: Trace, path: str | Path) -> None:
    """One row per sample t_0 .. t_K: the per-sample fields, then the per-step fields (empty
    on the last row); x and u under the state and control names, the others as field[i].
    The first line, '# nmpc trace {...}', holds the JSON that 'read_csv' needs: the fields
    and their row shapes, the names, the control bounds and the failure (pandas:
    read_csv(path, skiprows=1))."""
    n = len(trace.t)
    names = {"x": trace.state_names, "u": trace.control_names}
    columns, blocks, labels = [], [], []
    for name in SAMPLE_FIELDS + STEP_FIELDS:
        value = getattr(trace, name)
        if value is None or (name in STEP_FIELDS and len(value) != len(trace.u)):
            continue  # absent, or not recorded per step (a Trace built by hand): its default
        rows = np.asarray(value, dtype=str if name == "status" else None)
        shape = rows.shape[1:]
        columns.append([name, list(shape)])
        labels += _labels(name, shape, names.get(name, []))
        flat = rows.reshape(len(rows), -1) if shape else rows.reshape(-1, 1)
        blocks.append((name, flat))
    meta = {
        "columns": columns,
        "state_names": list(trace.state_names),
        "control_names": list(trace.control_names),
        "u_lb": None if trace.u_lb is None else [float(v) for v in np.ravel(trace.u_lb)],
        "u_ub": None if trace.u_ub is None else [float(v) for v in np.ravel(trace.u_ub)],
        "failure": trace.failure,
        "period": trace.period,
    }
    with Path(path).open("w", newline="") as fh:
        fh.write(_CSV_MAGIC + json.dumps(meta) + "\n")
        w = csv.writer(fh)
        w.writerow(labels)
        for i in range(n):
            row = []
            for _, flat in blocks:
                row += [_cell(v) for v in flat[i]] if i < len(flat) else [""] * flat.shape[1]
            w.writerow(row)


def read_csv(path: str | Path) -> dict:
    """The Trace fields of a CSV that 'write_csv' wrote."""
    with Path(path).open(newline="") as fh:
        first = fh.readline()
        if not first.startswith(_CSV_MAGIC):
            raise ValueError(f"{str(path)!r} is not a trace CSV written by Trace.save")
        meta = json.loads(first[len(_CSV_MAGIC) :])
        rows = list(csv.reader(fh))[1:]
    kw: dict = {
        "state_names": meta["state_names"],
        "control_names": meta["control_names"],
        "failure": meta["failure"],
        "period": meta.get("period"),
    }
    for key in ("u_lb", "u_ub"):
        kw[key] = None if meta[key] is None else np.array(meta[key], dtype=float)
    col = 0
    for name, shape in meta["columns"]:
        width = int(np.prod(shape)) if shape else 1
        n = len(rows) - (name in STEP_FIELDS)
        cells = [r[col : col + width] for r in rows[:n]]
        col += width
        if name == "status":
            kw[name] = [c[0] for c in cells]
            continue
        a = np.array(cells, dtype=float).reshape(n, *shape)
        if name == "iterations":
            a = a.astype(int)
        elif name in BOOL_FIELDS:
            a = a.astype(bool)
        kw[name] = a
    return kw


def _finite_median(v: np.ndarray) -> float:
    """The median of the finite entries (NaN if there are none)."""
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else float("nan")


def _rmse(e: np.ndarray) -> float:
    """sqrt(mean over rows of the squared row norms)."""
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def _components(components, nx: int) -> slice | list[int]:
    """All states (None), a slice, or a list of state indices in [0, nx), checked."""
    if components is None:
        return slice(None)
    if isinstance(components, slice):
        return components
    if isinstance(components, (str, bytes)) or not hasattr(components, "__iter__"):
        raise TypeError(
            f"components must be a slice or a list of state indices, got {given(components)}"
        )
    return [integer(i, "components entry", minimum=-nx, maximum=nx - 1) for i in components]
