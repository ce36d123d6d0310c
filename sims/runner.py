"""Running a scenario: the controller, the closed loop, the metrics and the video frames.

``OffsetFreeMPC`` wraps an ``MPC`` whose OCP has the disturbance parameter ``d`` of
``sims.scenarios``: before each solve it predicts the measured state from the previous one with
the model (RK4), and integrates the prediction error of the disturbed states into ``d``
(d += gain * error / dt), so a constant force, loss or slip is learned and compensated.
``run`` resets the plant, runs ``mpc.closed_loop`` and records the true plant states;
``prediction_error`` measures how far the nominal model (d = 0) drifts from MuJoCo over 1 s of
the run's own controls.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from nmpc.mpc import MPC, Controller, ModelPlant, StepInfo, Trace, closed_loop

from .render import Overlay, Polyline, Recorder
from .scenarios import Scenario

_PLAN_RGBA = (1.0, 0.45, 0.05, 1.0)


class OffsetFreeMPC(Controller):
    """``mpc`` with an integral estimate of its OCP's disturbance parameter ``d``.

    ``rows``: the state derivatives ``d`` is added to (``Scenario.disturbed``); ``gain``: the
    fraction of the one-step prediction error (per second) added each step; ``limit``: bound on
    |d|. The estimate is in ``last.extra["d"]``.
    """

    def __init__(
        self, mpc: MPC, rows: list[int], gain: float = 0.1, limit: float = 1.0, substeps: int = 4
    ) -> None:
        self.mpc = mpc
        self.rows = list(rows)
        self.gain, self.limit = float(gain), float(limit)
        self.nx, self.nu, self.dt = mpc.nx, mpc.nu, mpc.dt
        prob = mpc.prob
        x, u = ca.SX.sym("x", prob.nx), ca.SX.sym("u", prob.nu)
        p, t, h = ca.SX.sym("p", prob.np_), ca.SX.sym("t"), ca.SX.sym("h")
        r = ca.DM.zeros(prob.nr)

        def f(xk, tk):
            return prob.f(xk, u, p, tk, r)

        xk, dh = x, h / substeps
        for j in range(substeps):
            tj = t + j * dh
            k1 = f(xk, tj)
            k2 = f(xk + dh / 2 * k1, tj + dh / 2)
            k3 = f(xk + dh / 2 * k2, tj + dh / 2)
            k4 = f(xk + dh * k3, tj + dh)
            xk = xk + dh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self._predict = ca.Function("predict", [x, u, p, t, h], [xk])
        self._base = prob.parameter_vector(mpc.params)
        self._d_slice = _parameter_slice(prob, "d")
        self.reset()

    @property
    def prob(self):
        """The compiled OCP (for the trace's names and limits)."""
        return self.mpc.prob

    def reset(self) -> None:
        self.mpc.reset()
        self.d = np.zeros(len(self.rows))
        self._prev: tuple[np.ndarray, np.ndarray, float] | None = None
        self.last = StepInfo()

    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        if self._prev is not None:
            xp, up, tp = self._prev
            p = self._base.copy()
            p[self._d_slice] = self.d
            pred = np.array(self._predict(xp, up, p, tp, t - tp)).ravel()
            err = (np.asarray(x) - pred)[self.rows] / max(t - tp, 1e-9)
            self.d = np.clip(self.d + self.gain * err, -self.limit, self.limit)
        u = self.mpc.step(x, t, params={"d": self.d})
        self._prev = (np.array(x, dtype=float), u, float(t))
        self.last = self.mpc.last
        self.last.extra["d"] = self.d.copy()
        return u

    def margins(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        return self.mpc.margins(x, u, t)


def _parameter_slice(prob, name: str) -> slice:
    """Where parameter ``name`` sits in the compiled OCP's parameter vector."""
    start = 0
    for n, size in prob.parameter_names:
        if n == name:
            return slice(start, start + size)
        start += size
    raise ValueError(f"the OCP has no parameter {name!r}")


def make_controller(
    scn: Scenario,
    method: str = "multiple_shooting",
    N: int | None = None,
    dt: float | None = None,
    estimate: bool = True,
    max_iter: int = 100,
    options: dict | None = None,
    verbose: bool = False,
    solver: str = "ipopt",
    compiled: bool = False,
) -> Controller:
    """The scenario's MPC ('method' spec, 'N' intervals of 'dt', 'solver' with its
    'options', at most 'max_iter' iterations per step, NLP functions 'compiled' to C or
    not), offset-free unless 'estimate' is False."""
    mpc = MPC(
        scn.ocp,
        method,
        N=N or scn.N,
        dt=dt or scn.dt,
        solver=solver,
        compiled=compiled,
        options=options,
        max_iter=max_iter,
        verbose=verbose,
    )
    return OffsetFreeMPC(mpc, scn.disturbed, limit=scn.disturbance_limit) if estimate else mpc


@dataclass
class Run:
    """A finished run: the trace (measured states), the true plant states ``true_x``,
    the controller, its build time and the wall time of the loop (s)."""

    scenario: Scenario
    trace: Trace
    true_x: np.ndarray
    controller: Controller
    build_time: float
    wall_time: float
    outcome: dict = field(default_factory=dict)

    @property
    def window(self) -> float:
        """Start of the RMSE window: the scenario's, or the run's start if it ended before."""
        return self.scenario.window if self.scenario.window < self.trace.t[-1] else 0.0

    def rmse(self) -> float:
        """Position RMSE (m) of the true states against the reference over t >= window."""
        scn, tr = self.scenario, self.trace
        sel = tr.t >= self.window - 1e-9
        e = self.true_x[sel][:, scn.position] - tr.ref[sel][:, scn.position]
        return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def run(
    scn: Scenario,
    method: str = "multiple_shooting",
    N: int | None = None,
    dt: float | None = None,
    duration: float | None = None,
    estimate: bool = True,
    progress: bool = False,
    callback: Callable[[int, Scenario, Controller], None] | None = None,
    options: dict | None = None,
    verbose: bool = False,
    solver: str = "ipopt",
    compiled: bool = False,
) -> Run:
    """Build the controller, reset the plant to ``scn.x0`` and run the closed loop.

    ``callback(i, scenario, controller)`` is called after each step (the plant has moved on);
    'solver' and its 'options' solve each step ('compiled': NLP functions in C),
    'verbose' prints the solver's output.
    """
    start = time.perf_counter()
    ctrl = make_controller(
        scn,
        method,
        N,
        dt,
        estimate,
        options=options,
        verbose=verbose,
        solver=solver,
        compiled=compiled,
    )
    build_time = time.perf_counter() - start
    plant = scn.plant
    plant.reset(scn.x0)
    true_x = [plant.true_state]

    def on_step(i: int, _: object) -> None:
        true_x.append(plant.true_state)
        if callback is not None:
            callback(i, scn, ctrl)

    start = time.perf_counter()
    trace = closed_loop(
        ctrl,
        plant,
        duration=duration or scn.duration,
        dt=dt or scn.dt,
        reference=scn.reference,
        progress=progress,
        callback=on_step,
    )
    wall = time.perf_counter() - start
    xs = np.array(true_x)
    return Run(scn, trace, xs, ctrl, build_time, wall, scn.outcome(trace.t, xs))


def prediction_error(
    run: Run, horizon: float = 1.0, stride: int = 5, d: np.ndarray | None = None
) -> dict:
    """How far the prediction model drifts from MuJoCo in ``horizon`` seconds.

    From every ``stride``-th true state of the run, the model (RK4, 10 substeps per control
    period) with disturbance ``d`` (default 0: the nominal model) is driven open loop by the
    controls the run applied, and compared with the true plant state ``horizon`` later (or at
    the end of a shorter run). Returns the horizon used, the median and max position error (m)
    and the max error of every state over those windows.
    """
    scn, tr = run.scenario, run.trace
    dt = float(tr.t[1] - tr.t[0])
    H = min(max(1, int(round(horizon / dt))), tr.steps)
    starts = range(0, tr.steps - H + 1, stride)
    params = None if d is None else {"d": d}
    model = ModelPlant(scn.ocp, params=params, integrator="rk4", substeps=10)
    pos, full = [], []
    for i in starts:
        model.reset(run.true_x[i], tr.t[i])
        for k in range(H):
            model.apply(tr.u[i + k], dt)
        err = model.state - run.true_x[i + H]
        pos.append(np.linalg.norm(err[scn.position]))
        full.append(np.abs(err))
    return {
        "horizon": H * dt,
        "windows": len(pos),
        "position_median": float(np.median(pos)),
        "position_max": float(np.max(pos)),
        "state_max": np.max(full, axis=0),
    }


def frame_overlays(scn: Scenario, plan: np.ndarray | None) -> list[Overlay]:
    """The scenario's static overlays plus the predicted positions of ``plan`` (N+1, nx)."""
    lines: list[Overlay] = list(scn.overlays)
    if plan is not None:
        pts = plan[:, scn.position]
        z = 0.03 if pts.shape[1] == 2 else 0.0
        lines.append(Polyline(pts, _PLAN_RGBA, 0.006 if z else 0.004, z=z))
    return lines


def video_callback(
    recorder: Recorder, stride: int = 1
) -> Callable[[int, Scenario, Controller], None]:
    """A ``run`` callback capturing every ``stride``-th step with the plan and the overlays."""

    def capture(i: int, scn: Scenario, ctrl: Controller) -> None:
        if i % stride == 0:
            recorder.capture(scn.plant.data, frame_overlays(scn, ctrl.last.plan_x))

    return capture
