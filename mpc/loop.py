"""The closed loop: measure, step the controller, apply for one control period, repeat."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from .controller import Controller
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
) -> Trace:
    """Run ``controller`` against ``plant`` from the plant's current state.

    ``dt`` is the control period (default the controller's interval); the run lasts
    ``steps`` periods or ``duration`` seconds. ``reference(t)`` (vectorised, (len(t), nx))
    is recorded in the trace for tracking errors. ``callback(i, controller)`` is called after
    step i has been applied to the plant (for rendering: ``controller.last`` holds its plan).
    """
    dt = float(controller.dt if dt is None else dt)
    if controller.shifts_by_interval and abs(dt - controller.dt) > 1e-9 * max(1.0, dt):
        raise ValueError(
            f"the control period {dt} s differs from the controller's interval "
            f"{controller.dt} s, which its warm start shifts by each step"
        )
    if steps is None:
        if duration is None:
            raise ValueError("closed_loop needs steps or duration")
        steps = int(round(duration / dt))
    if steps < 1:
        raise ValueError(f"closed_loop needs at least one step, got {steps}")
    x, t = plant.state, plant.t
    ts, xs, us, infos, margins = [t], [x], [], [], []
    stats = {
        k: []
        for k in ("solve_time", "step_time", "iterations", "success", "fallback", "status", "cost")
    }
    bar = _progress(steps) if progress else None
    for i in range(steps):
        start = time.perf_counter()
        u = controller.step(x, t)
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
        ):
            stats[key].append(val)
        if info.plan is not None:
            infos.append(info)
        us.append(u)
        x = plant.apply(u, dt)
        t = plant.t
        ts.append(t)
        xs.append(x)
        if bar is not None:
            bar[0].update(bar[1], advance=1)
        if callback is not None:
            callback(i, controller)
    if bar is not None:
        bar[0].stop()
    margins.append(controller.margins(x, us[-1], t))
    tarr = np.array(ts)
    plans = [info.plan_x for info in infos]  # computed now, outside the timed steps
    plan_ts = [info.plan_t for info in infos]
    trace = Trace(
        t=tarr,
        x=np.array(xs),
        u=np.array(us),
        ref=None if reference is None else np.asarray(reference(tarr), float),
        plans=np.array(plans) if len(plans) == steps else None,
        plan_t=np.array(plan_ts) if len(plans) == steps else None,
        solve_time=np.array(stats["solve_time"]),
        step_time=np.array(stats["step_time"]),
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
    )
    return trace


def _progress(total: int):
    from rich.progress import Progress

    bar = Progress(transient=True)
    task = bar.add_task("closed loop", total=total)
    bar.start()
    return bar, task
