"""The closed loop: measure, estimate, step the controller, apply for one period, repeat."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from nmpc.ocp.validate import array, integer, optional, positive

from ..transcription.interrupt import Interrupted, interruptible, pending
from ..transcription.interrupt import check as check_interrupt
from ..transcription.outputs import output_path
from .controller import Controller
from .estimation import Estimator
from .plant import Plant
from .trace import TRACE_FORMATS, Trace

_STATS = ("solve_time", "step_time", "iterations", "success", "fallback", "status", "cost")
_STATS += ("capped", "recovery", "deadline_missed", "feedback_time")


def closed_loop(
    controller: Controller,
    plant: Plant,
    steps: int | None = None,
    duration: float | None = None,
    dt: float | None = None,
    reference: Callable[[np.ndarray], np.ndarray] | None = None,
    progress: bool = False,
    callback: Callable[[int, Controller], None] | None = None,
    estimator: Estimator | None = None,
    failure: Callable[[Plant], str | None] | None = None,
    save: str | Path | None = None,
) -> Trace:
    """Run ``controller`` against ``plant`` from the plant's current state.

    ``dt`` is the control period (default the controller's interval); the run lasts
    ``steps`` periods or ``duration`` seconds. ``reference(t)`` (vectorised, (len(t), nr))
    is evaluated at each sample as the run reaches it and recorded in the trace for tracking
    errors. ``callback(i, controller)`` is called after step i has been applied to the plant
    (for rendering: ``controller.last`` holds its plan).

    With an 'estimator' (reset by the caller), each step measures y = h(x) at the plant's
    measured state, updates the estimate with the command that acted over the last period
    ('controller.acting') and steps the controller from the estimated states, passing the
    estimated disturbances as its 'params'. 'failure(plant)', checked after every step,
    returns a message when the run must stop (a crash); with it given, the run also stops when
    the plant raises a RuntimeError (a diverged simulation). The trace then ends there and
    'trace.failure' says what happened.

    No run loses its results: an exception raised anywhere in the loop (the controller, the
    plant, the estimator, 'reference', 'callback') carries the trace of the steps that
    finished as 'err.trace', its 'failure' naming the exception, and values of the last
    sample that were not reached are NaN. Ctrl-C inside a solve or an integration raises
    'KeyboardInterrupt' ('Interrupted'), not a failed step or a CVODES error. 'save' (a .npz or
    .csv path, checked before the first step) writes the trace when the run ends, normally
    or by an exception.
    """
    if not isinstance(controller, Controller):
        raise TypeError(f"controller must be a Controller, got {type(controller).__name__}")
    if not isinstance(plant, Plant):
        raise TypeError(f"plant must be a Plant, got {type(plant).__name__}")
    dt = controller.dt if dt is None else positive(dt, "dt")
    steps = optional(integer, steps, "steps", minimum=1)
    duration = optional(positive, duration, "duration")
    if steps is not None and duration is not None:
        raise ValueError(f"give steps or duration, not both (got {steps} and {duration})")
    if reference is not None and not callable(reference):
        raise TypeError(f"reference must be a function of the times, got {reference!r}")
    if callback is not None and not callable(callback):
        raise TypeError(f"callback must be a function (i, controller), got {callback!r}")
    save_path = None if save is None else output_path(save, "save", TRACE_FORMATS)
    if controller.shifts_by_interval and abs(dt - controller.dt) > 1e-9 * max(1.0, dt):
        raise ValueError(
            f"the control period {dt} s differs from the controller's interval "
            f"{controller.dt} s, which its warm start shifts by each step"
        )
    if estimator is not None:
        if not isinstance(estimator, Estimator):
            raise TypeError(f"estimator must be an Estimator, got {type(estimator).__name__}")
        if estimator.model.nx != controller.nx:
            raise ValueError(
                f"the estimator estimates {estimator.model.nx} states, the controller takes "
                f"{controller.nx}"
            )
    if failure is not None and not callable(failure):
        raise TypeError(f"failure must be a function of the plant, got {failure!r}")
    if steps is None:
        if duration is None:
            raise ValueError("closed_loop needs steps or duration")
        steps = round(duration / dt)
        if steps < 1:
            raise ValueError(f"duration {duration} s is shorter than one period of {dt} s")
    run = _Run(controller, plant)
    with interruptible():
        try:
            run.loop(steps, dt, reference, progress, callback, estimator, failure)
        except BaseException as err:
            signum = pending()
            trace = run.trace(f"{type(err).__name__}: {err}".rstrip(": "))
            if signum is not None and not isinstance(err, KeyboardInterrupt):
                interrupted = Interrupted(signum)  # the solver or CVODES turned it into this
                interrupted.trace = trace
                _save(trace, save_path)
                raise interrupted from err
            err.trace = trace
            _save(trace, save_path)
            raise
    trace = run.trace(run.failed)
    _save(trace, save_path)
    return trace


def _save(trace: Trace, path: Path | None) -> None:
    if path is not None:
        trace.save(path)


class _Run:
    """What a closed loop has recorded so far; a step's entries are added once it finished."""

    def __init__(self, controller: Controller, plant: Plant) -> None:
        self.controller = controller
        self.ts, self.xs, self.truth = [plant.t], [plant.state], [plant.true_state]
        self.plant = plant
        self.us: list[np.ndarray] = []
        self.infos: list = []
        self.margins: list[np.ndarray] = []
        self.stats: dict[str, list] = {k: [] for k in _STATS}
        self.refs: list[np.ndarray] = []
        self.estimates: list[tuple[np.ndarray, np.ndarray]] = []
        self.est_time: list[float] = []
        self.failed = ""
        self.period = float("nan")

    def loop(self, steps, dt, reference, progress, callback, estimator, failure) -> None:
        controller, plant = self.controller, self.plant
        self.period = dt
        x, t = self.xs[0], self.ts[0]
        acted = None

        def estimate(x: np.ndarray, t: float) -> tuple[np.ndarray, dict | None]:
            start = time.perf_counter()
            z, P = estimator.update(estimator.model.output(x), acted, t)
            self.est_time.append(time.perf_counter() - start)
            self.estimates.append((z, np.sqrt(np.maximum(np.diag(P), 0.0))))
            return estimator.model.state(z), estimator.model.parameters(z) or None

        def record_reference(t: float) -> None:
            if reference is not None:
                self.refs.append(reference_values(reference, np.array([t]), controller.nx)[0])

        bar = _progress(steps) if progress else None
        try:
            for i in range(steps):
                record_reference(t)
                xc, params = (x, None) if estimator is None else estimate(x, t)
                start = time.perf_counter()
                if params is None:
                    u = controller.step(xc, t)
                else:
                    u = controller.step(xc, t, params=params)
                elapsed = time.perf_counter() - start
                check_interrupt()  # a solver that turned Ctrl-C into a failed step
                info = controller.last
                margin = controller.margins(x, u, t)
                acted = controller.acting(u, t, dt)
                try:
                    x, t = plant.apply(u, dt), plant.t
                except RuntimeError as err:
                    check_interrupt()  # CVODES turns Ctrl-C into a RuntimeError
                    if failure is None:
                        raise
                    self.failed = f"diverged at t = {t:.2f} s: {err}"
                    x, t = plant.state, t + dt
                row = (info.solve_time, elapsed, info.iterations, info.success, info.fallback)
                row += (info.status, info.cost, info.capped, info.mode == "recovery")
                row += (info.deadline_missed, info.extra.get("feedback_time", np.nan))
                for key, val in zip(_STATS, row, strict=True):
                    self.stats[key].append(val)
                if info.plan is not None:
                    self.infos.append(info)
                self.us.append(u)
                self.margins.append(margin)
                self.ts.append(t)
                self.xs.append(x)
                self.truth.append(plant.true_state)
                if bar is not None:
                    bar[0].update(bar[1], advance=1)
                if callback is not None:
                    callback(i, controller)
                self.failed = self.failed or (failure(plant) if failure is not None else None) or ""
                if self.failed:
                    break
        finally:
            if bar is not None:
                bar[0].stop()
        record_reference(t)
        if estimator is not None:
            estimate(x, t)
        self.margins.append(controller.margins(x, self.us[-1], t))

    def trace(self, failed: str) -> Trace:
        """The trace of the finished steps; rows of the last sample not reached are NaN."""
        done = len(self.us)
        n = done + 1
        plans = [info.plan_x for info in self.infos]  # computed now, outside the timed steps
        plan_ts = [info.plan_t for info in self.infos]
        prob = getattr(self.controller, "prob", None)
        same = len({m.size for m in self.margins}) <= 1
        return Trace(
            t=np.array(self.ts),
            x=np.array(self.xs),
            u=np.array(self.us, dtype=float).reshape(done, self.controller.nu),
            ref=_rows(self.refs, n),
            plans=np.array(plans) if len(plans) == done > 0 else None,
            plan_t=np.array(plan_ts) if len(plans) == done > 0 else None,
            solve_time=np.array(self.stats["solve_time"], dtype=float),
            step_time=np.array(self.stats["step_time"], dtype=float),
            feedback_time=np.array(self.stats["feedback_time"], dtype=float),
            iterations=np.array(self.stats["iterations"], dtype=int),
            success=np.array(self.stats["success"], dtype=bool),
            fallback=np.array(self.stats["fallback"], dtype=bool),
            status=[str(s) for s in self.stats["status"]],
            cost=np.array(self.stats["cost"], dtype=float),
            capped=np.array(self.stats["capped"], dtype=bool),
            recovery=np.array(self.stats["recovery"], dtype=bool),
            deadline_missed=np.array(self.stats["deadline_missed"], dtype=bool),
            period=self.period,
            margins=_rows(self.margins, n) if same else None,
            state_names=list(getattr(prob, "state_names", [])),
            control_names=list(getattr(prob, "control_names", [])),
            u_lb=getattr(prob, "u_lb", None),
            u_ub=getattr(prob, "u_ub", None),
            x_true=np.array(self.truth),
            x_hat=_rows([z for z, _ in self.estimates], n),
            x_std=_rows([s for _, s in self.estimates], n),
            estimate_time=_rows(self.est_time, n),
            failure=failed,
        )


def _rows(values: list, n: int) -> np.ndarray | None:
    """The first n entries as an array, padded with NaN to n (None if there are none)."""
    if not values:
        return None
    a = np.array(values[:n], dtype=float)
    pad = np.full((n - len(a), *a.shape[1:]), np.nan)
    return np.concatenate([a, pad]) if len(pad) else a


def reference_values(reference: Callable, t: np.ndarray, nx: int) -> np.ndarray:
    """reference(t) as a (len(t), m) array of the first m <= nx states (a 1-D result is
    taken for one state only when there is one), or a ValueError naming its shape."""
    ref = array(reference(t), "reference(t)")
    if ref.ndim == 1 and nx == 1:
        ref = ref[:, None]
    if ref.ndim != 2 or ref.shape[0] != t.size or not 1 <= ref.shape[1] <= nx:
        raise ValueError(
            f"reference(t) must return shape ({t.size}, m) for {t.size} times and the first "
            f"m <= {nx} states, got {ref.shape}"
        )
    return ref


def _progress(total: int):
    from rich.progress import Progress

    bar = Progress(transient=True)
    task = bar.add_task("closed loop", total=total)
    bar.start()
    return bar, task
