"""The closed loop: measure, estimate, step the controller, apply for one period, repeat."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from .controller import Controller
from .estimation import Estimator
from .plant import Plant
from .trace import Trace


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
) -> Trace:
    """Run ``controller`` against ``plant`` from the plant's current state.

    ``dt`` is the control period (default the controller's interval); the run lasts
    ``steps`` periods or ``duration`` seconds. ``reference(t)`` (vectorised, (len(t), nx))
    is recorded in the trace for tracking errors. ``callback(i, controller)`` is called after
    step i has been applied to the plant (for rendering: ``controller.last`` holds its plan).

    With an 'estimator' (reset by the caller), each step measures y = h(x) at the plant's
    measured state, updates the estimate with the command that acted over the last period
    ('controller.acting') and steps the controller from the estimated states, passing the
    estimated disturbances as its 'params'. 'failure(plant)', checked after every step,
    returns a message when the run must stop (a crash); with it given, the run also stops when
    the plant raises a RuntimeError (a diverged simulation). The trace then ends there and
    'trace.failure' says what happened.
    """
    dt = float(controller.dt if dt is None else dt)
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
        steps = int(round(duration / dt))
    if steps < 1:
        raise ValueError(f"closed_loop needs at least one step, got {steps}")
    x, t = plant.state, plant.t
    ts, xs, us, infos, margins = [t], [x], [], [], []
    truth = [plant.true_state]
    stats = {
        k: []
        for k in ("solve_time", "step_time", "iterations", "success", "fallback", "status", "cost")
    }
    stats["feedback_time"] = []
    estimates, est_time = [], []
    acted = None
    failed = ""

    def estimate(x: np.ndarray, t: float) -> tuple[np.ndarray, dict | None]:
        start = time.perf_counter()
        z, P = estimator.update(estimator.model.output(x), acted, t)
        est_time.append(time.perf_counter() - start)
        estimates.append((z, np.sqrt(np.maximum(np.diag(P), 0.0))))
        return estimator.model.state(z), estimator.model.parameters(z) or None

    bar = _progress(steps) if progress else None
    for i in range(steps):
        xc, params = (x, None) if estimator is None else estimate(x, t)
        start = time.perf_counter()
        u = controller.step(xc, t) if params is None else controller.step(xc, t, params=params)
        elapsed = time.perf_counter() - start
        info = controller.last
        margins.append(controller.margins(x, u, t))
        for key, val in (
            ("solve_time", info.solve_time),
            ("step_time", elapsed),
            ("iterations", info.iterations),
            ("success", info.success),
            ("fallback", info.fallback),
            ("status", info.status),
            ("cost", info.cost),
            ("feedback_time", info.extra.get("feedback_time", np.nan)),
        ):
            stats[key].append(val)
        if info.plan is not None:
            infos.append(info)
        us.append(u)
        acted = controller.acting(u, t, dt)
        try:
            x, t = plant.apply(u, dt), plant.t
        except RuntimeError as err:
            if failure is None:
                raise
            failed = f"diverged at t = {t:.2f} s: {err}"
            x, t = plant.state, t + dt
        ts.append(t)
        xs.append(x)
        truth.append(plant.true_state)
        if bar is not None:
            bar[0].update(bar[1], advance=1)
        if callback is not None:
            callback(i, controller)
        failed = failed or (failure(plant) if failure is not None else None) or ""
        if failed:
            break
    if bar is not None:
        bar[0].stop()
    if estimator is not None:
        estimate(x, t)
    margins.append(controller.margins(x, us[-1], t))
    tarr = np.array(ts)
    done = len(us)
    plans = [info.plan_x for info in infos]  # computed now, outside the timed steps
    plan_ts = [info.plan_t for info in infos]
    trace = Trace(
        t=tarr,
        x=np.array(xs),
        u=np.array(us),
        ref=None if reference is None else np.asarray(reference(tarr), float),
        plans=np.array(plans) if len(plans) == done else None,
        plan_t=np.array(plan_ts) if len(plans) == done else None,
        solve_time=np.array(stats["solve_time"]),
        step_time=np.array(stats["step_time"]),
        feedback_time=np.array(stats["feedback_time"], dtype=float),
        iterations=np.array(stats["iterations"], dtype=int),
        success=np.array(stats["success"], dtype=bool),
        fallback=np.array(stats["fallback"], dtype=bool),
        status=[str(s) for s in stats["status"]],
        cost=np.array(stats["cost"], dtype=float),
        margins=np.array(margins)
        if margins and all(m.size == margins[0].size for m in margins)
        else None,
        state_names=list(getattr(getattr(controller, "prob", None), "state_names", [])),
        control_names=list(getattr(getattr(controller, "prob", None), "control_names", [])),
        u_lb=getattr(getattr(controller, "prob", None), "u_lb", None),
        u_ub=getattr(getattr(controller, "prob", None), "u_ub", None),
        x_true=np.array(truth),
        x_hat=np.array([z for z, _ in estimates]) if estimates else None,
        x_std=np.array([s for _, s in estimates]) if estimates else None,
        estimate_time=np.array(est_time) if estimates else None,
        failure=failed,
    )
    return trace


def _progress(total: int):
    from rich.progress import Progress

    bar = Progress(transient=True)
    task = bar.add_task("closed loop", total=total)
    bar.start()
    return bar, task
