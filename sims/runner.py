"""Running a scenario: the controller, the estimator, the closed loop, the metrics, the frames.

'make_controller' builds the scenario's MPC, behind 'DelayCompensation' when the plant has
an actuation delay; 'make_estimator' an EKF or an MHE of its OCP that measures the chosen
quantities and estimates the disturbance parameter 'd' as states (offset-free MPC: a constant
force, loss or slip is learned and compensated). 'run' resets the plant and the estimator,
runs 'mpc.closed_loop' until the end or the scenario's first failure, and records the true
plant states; 'prediction_error' measures how far the nominal model (d = 0) drifts from
MuJoCo over 1 s of the controls that acted.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from nmpc.mpc import (
    MPC,
    Controller,
    DelayCompensation,
    Estimator,
    ModelPlant,
    Trace,
    closed_loop,
    get_estimator,
)
from nmpc.mpc.estimation import block_slices

from .render import Overlay, Polyline, Recorder, fitted_camera
from .scenarios import REFERENCE_RGBA, Scenario, measured_states

_PLAN_RGBA = (1.0, 0.45, 0.05, 1.0)
#: what the videos' legend names: the reference path and the predicted plan
LEGEND = (("reference", REFERENCE_RGBA), ("plan", _PLAN_RGBA))
#: the estimators 'nmpc sim --estimator' offers besides none
ESTIMATOR_NAMES = ("ekf", "mhe")


def make_controller(
    scn: Scenario,
    method: str = "multiple_shooting",
    N: int | None = None,
    dt: float | None = None,
    max_iter: int = 100,
    options: dict | None = None,
    verbose: bool = False,
    delay: int | None = None,
    solver: str = "ipopt",
    compiled: bool = False,
    max_time: float | str | None = "period",
) -> Controller:
    """The scenario's MPC ('method' spec, 'N' intervals of 'dt', 'solver' with its
    'options', at most 'max_iter' iterations and 'max_time' seconds per step (MPC's default
    deadline), NLP functions 'compiled' to C or not), compensating 'delay' control periods
    of actuation delay (default: the plant's)."""
    mpc = MPC(
        scn.ocp,
        method,
        N=N or scn.N,
        dt=dt or scn.dt,
        solver=solver,
        compiled=compiled,
        options=options,
        max_iter=max_iter,
        max_time=max_time,
        verbose=verbose,
    )
    delay = scn.plant.delay if delay is None else delay
    if not delay:
        return mpc
    return DelayCompensation(mpc, mpc.prob, delay, u0=scn.plant.u_idle)


def make_estimator(
    scn: Scenario,
    kind: str = "ekf",
    measure: Sequence[str] | None = None,
    dt: float | None = None,
) -> Estimator:
    """An estimator ('ekf', 'mhe' or a spec such as 'mhe:window=20') of the scenario's OCP:
    it measures 'measure' (default every declared measurement) with the plant's noise where
    the plant has some (else the declared std) and estimates the scenario's disturbances within
    their bounds; its tuning is the scenario's."""
    prob = scn.ocp.compile()
    names = [n for n, _ in prob.measurement_names] if measure is None else list(measure)
    noise = np.asarray(scn.plant.noise_std, dtype=float)
    std = {}
    for name in names:
        rows = noise[measured_states(prob, name)]
        if np.any(rows > 0):
            std[name] = np.where(
                rows > 0, rows, prob.y_std[block_slices(prob.measurement_names)[name]]
            )
    options = dict(
        measure=names,
        disturbance=list(scn.disturbances),
        process_std=scn.process_std,
        disturbance_std=scn.disturbance_std,
        measurement_std=std,
        initial_std=scn.initial_std,
        disturbance_bounds=scn.disturbance_bounds,
    )
    if kind.partition(":")[0] == "mhe":
        options["dt"] = dt or scn.dt
    return get_estimator(kind, prob, **options)


@dataclass
class Run:
    """A finished run: the trace (measured, true and estimated states), the controller and
    the estimator (None for none), their build time and the wall time of the loop (s); the
    controls that acted on the plant (delayed) and the scenario's outcome checks."""

    scenario: Scenario
    trace: Trace
    controller: Controller
    estimator: Estimator | None
    build_time: float
    wall_time: float
    acted: np.ndarray
    outcome: dict = field(default_factory=dict)

    @property
    def true_x(self) -> np.ndarray:
        """The true plant states (K+1, nx)."""
        return self.trace.x_true

    @property
    def window(self) -> float:
        """Start of the RMSE window: the scenario's, or the run's start if it ended before."""
        return self.scenario.window if self.scenario.window < self.trace.t[-1] else 0.0

    def rmse(self) -> float:
        """Position RMSE (m) of the true states against the reference over t >= window."""
        return self.trace.tracking_rmse(self.scenario.position, self.window)

    def estimation_rmse(self, components: list[int] | None = None) -> float:
        """RMSE of the estimated against the true states (default the position) over t >=
        window."""
        comps = self.scenario.position if components is None else components
        return self.trace.estimation_rmse(comps, self.window)


def run(
    scn: Scenario,
    method: str = "multiple_shooting",
    N: int | None = None,
    dt: float | None = None,
    duration: float | None = None,
    estimator: str | None = "ekf",
    measure: Sequence[str] | None = None,
    progress: bool = False,
    callback: Callable[[int, Scenario, Controller], None] | None = None,
    options: dict | None = None,
    verbose: bool = False,
    solver: str = "ipopt",
    compiled: bool = False,
    max_time: float | str | None = "period",
) -> Run:
    """Build the controller and the estimator ('estimator' a name or spec, None for the
    plain loop on the measured state), reset the plant and the estimator to 'scn.x0' and run
    the closed loop until the end or the scenario's first failure (then 'trace.failure'
    says what happened, for example 'crashed at t = 0.90 s: altitude 0.01 m'). An exception
    in the loop (Ctrl-C included) carries the run up to it as 'err.run' (without outcome),
    once a step has finished.

    ``callback(i, scenario, controller)`` is called after each step (the plant has moved on);
    'solver' and its 'options' solve each step ('compiled': NLP functions in C), capped at
    'max_time' (MPC's default deadline; None: no cap), 'verbose' prints the solver's output.
    """
    dt = dt or scn.dt
    start = time.perf_counter()
    # the estimator first: its measurement names are checked before the controller is built
    est = None if estimator is None else make_estimator(scn, estimator, measure, dt)
    if est is None and measure is not None:
        raise ValueError("measuring only some quantities needs an estimator (ekf or mhe)")
    ctrl = make_controller(
        scn,
        method,
        N,
        dt,
        options=options,
        verbose=verbose,
        solver=solver,
        compiled=compiled,
        max_time=max_time,
    )
    build_time = time.perf_counter() - start
    plant = scn.plant
    plant.reset(scn.x0)
    if est is not None:
        est.reset(scn.x0, plant.t)
    acted = []

    def on_step(i: int, _: object) -> None:
        acted.append(plant.applied_control)
        if callback is not None:
            callback(i, scn, ctrl)

    def failure(_: object) -> str | None:
        found = scn.failure(plant.true_state)
        return None if found is None else f"{found[0]} at t = {plant.t:.2f} s: {found[1]}"

    start = time.perf_counter()
    try:
        trace = closed_loop(
            ctrl,
            plant,
            duration=duration or scn.duration,
            dt=dt,
            reference=scn.reference,
            progress=progress,
            callback=on_step,
            estimator=est,
            failure=failure,
        )
    except BaseException as err:
        trace = getattr(err, "trace", None)
        if trace is not None and trace.steps:  # the run up to the exception, as 'err.run'
            wall = time.perf_counter() - start
            err.run = Run(scn, trace, ctrl, est, build_time, wall, np.array(acted[: trace.steps]))
        raise
    wall = time.perf_counter() - start
    outcome = scn.outcome(trace.t, trace.x_true)
    return Run(scn, trace, ctrl, est, build_time, wall, np.array(acted), outcome)


def prediction_error(
    run: Run, horizon: float = 1.0, stride: int = 5, params: dict | None = None
) -> dict:
    """How far the prediction model drifts from MuJoCo in ``horizon`` seconds.

    From every ``stride``-th true state of the run, the model (RK4, 10 substeps per control
    period) with the model parameters 'params' (default the nominal ones, no disturbance;
    for example the estimated {'d': ..., 'k': ...}) is driven open loop by the
    controls that acted on the plant (after its delay), and compared with the true plant state
    'horizon' later (or at the end of a shorter run). Returns the horizon used, the median
    and max position error (m) and the max error of every state over those windows.
    """
    scn, tr = run.scenario, run.trace
    dt = float(tr.t[1] - tr.t[0])
    H = min(max(1, int(round(horizon / dt))), tr.steps)
    starts = range(0, tr.steps - H + 1, stride)
    model = ModelPlant(scn.ocp, params=params, integrator="rk4", substeps=10)
    pos, full = [], []
    for i in starts:
        model.reset(run.true_x[i], tr.t[i])
        for k in range(H):
            model.apply(run.acted[i + k], dt)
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


def scenario_camera(scn: Scenario, view: str) -> str | object:
    """The camera of 'view' (chase, overview, top) for the scenario: a fitted one sees the
    start, the reference path and the obstacles of the overlays."""
    pts = [np.atleast_2d(scn.plant.true_state[scn.position])]
    for ob in scn.overlays:
        pts.append(ob.points if isinstance(ob, Polyline) else np.atleast_2d(ob.pos))
    pts = [np.column_stack([p, np.zeros(len(p))]) if p.shape[1] == 2 else p for p in pts]
    return fitted_camera(scn.plant.model, view, np.vstack(pts))


def readout(i: int, scn: Scenario, ctrl: Controller) -> list[tuple[str, str]]:
    """The video's text: time, speed, the last solve time, whether the step failed."""
    x = scn.plant.true_state
    speed = float(np.linalg.norm(x[scn.velocity])) if scn.velocity else float("nan")
    last = ctrl.last
    rows = [
        ("t", f"{scn.plant.data.time:.2f} s"),
        ("speed", f"{speed:.2f} m/s"),
        ("solve", f"{1e3 * last.solve_time:.1f} ms"),
    ]
    if not last.success:
        rows.append(("step", "FAILED, fallback" if last.fallback else "FAILED"))
    return rows


def video_callback(
    recorder: Recorder, stride: int = 1
) -> Callable[[int, Scenario, Controller], None]:
    """A 'run' callback capturing every 'stride'-th step with the plan, the overlays and the
    readout (time, speed, solve time, failed steps)."""

    def capture(i: int, scn: Scenario, ctrl: Controller) -> None:
        if i % stride == 0:
            lines = frame_overlays(scn, ctrl.last.plan_x)
            recorder.capture(scn.plant.data, lines, readout(i, scn, ctrl))

    return capture
