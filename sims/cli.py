"""``nmpc sim drone|car``: one closed-loop scenario in MuJoCo, its summary, plot, video and trace.

The parser (flags and help) is ``nmpc.cli``'s; ``cmd_sim`` runs the parsed command.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from nmpc.mpc.estimation import block_slices
from nmpc.mpc.trace import deadline_text
from nmpc.transcription.interrupt import Interrupted, interruptible
from nmpc.transcription.outputs import figure_formats, output_path
from nmpc.transcription.solvers import parse_solver_options

if TYPE_CHECKING:
    from .runner import Run
    from .scenarios import Mismatch

VIDEO_FORMATS = (".mp4", ".gif")
TRACE_FORMATS = (".npz", ".csv")
#: video frames per second aimed at; frames are every k-th control step, played in real time
TARGET_FPS = 30.0


def _check_paths(args: argparse.Namespace) -> None:
    """Check the output files before anything runs: a known format, a directory that exists
    (created if missing) or a file in the way, named by the flag."""
    for path, formats, flag in (
        (args.video, VIDEO_FORMATS, "--video"),
        (args.out, TRACE_FORMATS, "--out"),
        (args.plot, figure_formats(), "--plot"),
    ):
        if path is not None:
            output_path(path, flag, formats)


def _mismatch_text(m: Mismatch) -> str:
    """The ``Mismatch`` options that differ from their defaults."""
    if isinstance(m.noise, dict):
        noise = ", ".join(f"{k} {v:g}" for k, v in m.noise.items())
        noise = f"noise std {noise}" if m.noise else ""
    else:
        noise = f"noise std {m.noise:g} on every state" if m.noise else ""
    parts = [
        noise,
        f"delay {m.delay} steps" if m.delay else "",
        f"wind {tuple(m.wind)} N" if any(m.wind) else "",
        f"payload {m.payload:g} kg" if m.payload else "",
        f"friction x{m.friction:g}" if m.friction != 1.0 else "",
    ]
    return ", ".join(p for p in parts if p) or "none added"


def _estimator_rows(res: Run) -> list[tuple[str, str]]:
    """What the estimator measured, how well it estimated, and its final disturbances."""
    import numpy as np

    from .runner import prediction_error

    est, tr, scn = res.estimator, res.trace, res.scenario
    if est is None:
        return [("estimator", "none: the controller sees the measured state")]
    m = est.model
    sensors = ", ".join(
        f"{name} (std " + np.array2string(m.r[s], precision=3, separator=" ") + ")"
        for name, s in block_slices(m.y_names).items()
    )
    ms = 1e3 * np.median(tr.estimate_time)
    dist = m.parameters(tr.x_hat[-1])
    pe = prediction_error(res, params=dist)
    return [
        ("estimator", f"{est.name.upper()} measuring {sensors}; {ms:.1f} ms per update"),
        (
            "estimation",
            f"position RMSE {res.estimation_rmse() * 1e3:.3g} mm, velocity RMSE "
            f"{res.estimation_rmse(scn.velocity):.3g} m/s over t >= {res.window:g} s "
            "(estimate against the true plant state)",
        ),
        (
            "disturbance",
            "final estimate "
            + ", ".join(
                f"{k} = " + np.array2string(v, precision=3, suppress_small=True)
                for k, v in dist.items()
            )
            + f" (d on the derivatives of states {scn.disturbed}); the model with it drifts "
            f"from MuJoCo by {pe['position_median'] * 1e3:.2f} mm (median, max "
            f"{pe['position_max'] * 1e3:.2f} mm) in {pe['horizon']:.2g} s",
        ),
    ]


def print_summary(res: Run, method: str, mismatch: Mismatch) -> None:
    """Print the headline numbers of a 'sims.runner.Run' (tracking, estimation, constraints,
    solver, model error, outcome, failure)."""
    from .runner import prediction_error

    scn, tr = res.scenario, res.trace
    s = tr.summary()
    ctrl = res.controller
    mpc = getattr(ctrl, "controller", ctrl)
    dt = float(tr.t[1] - tr.t[0])
    pe = prediction_error(res)
    unit = 1e3 if res.rmse() < 0.1 else 1.0
    u = "mm" if unit == 1e3 else "m"
    delay = getattr(ctrl, "delay", 0)
    rows = [
        ("scenario", f"{scn.vehicle} {scn.name}: {scn.description}"),
        (
            "controller",
            f"{method}, N = {mpc.method.N}, dt = {dt:g} s ({1 / dt:.0f} Hz), "
            f"horizon {mpc.T:.2f} s"
            + (f", compensating a {delay}-period actuation delay" if delay else ""),
        ),
        (
            "plant",
            f"MuJoCo, physics step {scn.plant.timestep:g} s; mismatch {_mismatch_text(mismatch)}",
        ),
        (
            "run",
            f"{tr.steps} steps, {tr.t[-1] - tr.t[0]:.2f} s simulated in "
            f"{res.wall_time:.1f} s (controller built in {res.build_time:.2f} s)",
        ),
        (
            "tracking",
            f"position RMSE {res.rmse() * unit:.3g} {u} over t >= {res.window:g} s "
            "(true plant state against the reference)",
        ),
        *_estimator_rows(res),
        (
            "constraints",
            f"max violation {s['max_violation']:.3g} (path constraints and bounds "
            "at the measured states)",
        ),
        (
            "solve time",
            f"median {s['solve_time_median'] * 1e3:.1f} ms, p95 "
            f"{s['solve_time_p95'] * 1e3:.1f} ms, max {s['solve_time_max'] * 1e3:.1f}"
            f" ms; iterations median {s['iterations_median']:.0f}",
        ),
        (
            "failures",
            f"{s['failed_steps']} failed steps, {s['fallback_steps']} fallback steps, "
            f"{s['capped_steps']} capped, {s['recovery_steps']} recovery steps",
        ),
        ("deadline", deadline_text(s)),
        (
            "model error",
            f"nominal model vs MuJoCo over {pe['horizon']:.2g} s of the applied "
            f"controls: position median {pe['position_median'] * 1e3:.2f} mm, max "
            f"{pe['position_max'] * 1e3:.2f} mm ({pe['windows']} windows)",
        ),
    ]
    rows += [("outcome", f"{k}: {v:.4g}") for k, v in res.outcome.items()]
    if tr.failure:
        rows.append(("FAILED", tr.failure))
    for key, text in rows:
        print(f"{key:12s}{text}")


def _noise(items: list[tuple[str | None, float]] | None) -> float | dict:
    """--noise values as a Mismatch's noise: {name: std}, or one bare std for every state."""
    items = items or []
    bare = [std for name, std in items if name is None]
    if bare and len(items) > 1:
        raise ValueError("--noise: give NAME=STD per measured quantity, or one bare STD")
    return bare[0] if bare else dict(items)


def _measure(items: list[str] | None) -> list[str] | None:
    """--measure values (repeatable, comma-separated) as a list of names, None for all."""
    if not items:
        return None
    return [n.strip() for item in items for n in item.split(",") if n.strip()]


def cmd_sim(args: argparse.Namespace) -> int:
    """Run 'nmpc sim': build the scenario, close the loop, print the summary, write files;
    the exit status is 1 when the run failed (a crash), else 0. Stopped by SIGINT or SIGTERM
    (130, 143) or an exception, it still writes the trace, the plot and the video so far."""
    _check_paths(args)
    from .render import try_make_recorder
    from .runner import ESTIMATOR_NAMES, LEGEND, run, scenario_camera, video_callback
    from .scenarios import DEFAULT_SCENARIO, Mismatch, build

    estimator = None if args.estimator == "none" else args.estimator
    if estimator is not None and estimator.partition(":")[0] not in ESTIMATOR_NAMES:
        raise ValueError(
            f"--estimator must be none or one of {list(ESTIMATOR_NAMES)}, got {args.estimator!r}"
        )
    measure = _measure(args.measure)
    if estimator is None and measure is not None:
        raise ValueError("--measure needs an estimator: --estimator ekf or mhe")
    name = args.scenario or DEFAULT_SCENARIO[args.vehicle]
    mismatch = Mismatch(
        _noise(args.noise), args.delay, tuple(args.wind), args.payload, args.friction, args.seed
    )
    scn = build(args.vehicle, name, mismatch)
    dt = args.dt or scn.dt
    steps = round(dt / scn.plant.timestep)
    if steps < 1 or abs(steps * scn.plant.timestep - dt) > 1e-9:
        raise ValueError(f"--dt {dt} must be a multiple of the physics step {scn.plant.timestep}")
    if args.intervals is not None and args.intervals < 1:
        raise ValueError(
            f"-N/--intervals must be a positive number of intervals, got {args.intervals}"
        )
    if args.duration is not None and not args.duration >= dt:
        raise ValueError(f"--duration must be at least one control period, got {args.duration}")
    recorder, why = None, ""
    stride = max(1, round(1.0 / (dt * TARGET_FPS)))
    if args.video:
        scn.plant.reset(scn.x0)  # the start is in the fitted cameras' view
        camera = scn.camera if args.camera == "chase" else scenario_camera(scn, args.camera)
        recorder, why = try_make_recorder(
            scn.plant.model, args.video, camera=camera, fps=1.0 / (dt * stride), legend=LEGEND
        )
    try:
        with interruptible(signal.SIGINT, signal.SIGTERM):
            res = run(
                scn,
                args.method,
                args.intervals,
                dt,
                args.duration,
                estimator=estimator,
                measure=measure,
                progress=not args.quiet,
                options=parse_solver_options(args.solver_option, [args.solver]),
                verbose=args.verbose,
                callback=video_callback(recorder, stride) if recorder else None,
                solver=args.solver,
                compiled=args.compiled,
            )
    except BaseException as err:
        if recorder is not None:
            recorder.close()
            frames = recorder.frames_written
            print(f"{'video':12s}{Path(args.video).resolve()} ({frames} frames)", file=sys.stderr)
            recorder = None
        partial = getattr(err, "run", None)
        if partial is None:
            raise
        print(
            f"nmpc sim: stopped after {partial.trace.steps} steps: {partial.trace.failure}",
            file=sys.stderr,
        )
        _write(partial, args, name, file=sys.stderr)
        if isinstance(err, Interrupted):
            return err.exit_status
        raise
    finally:
        if recorder is not None:
            recorder.close()
    print_summary(res, args.method, mismatch)
    if args.video:
        if recorder is None:
            print(f"{'video':12s}not written: {why}")
        else:
            print(
                f"{'video':12s}{Path(args.video).resolve()} ({recorder.frames_written} frames, "
                f"{recorder.fps:.0f} fps, rendered at {recorder.render_rate:.0f} frames/s)"
            )
    _write(res, args, name)
    return 1 if res.trace.failure else 0


def _write(res: Run, args: argparse.Namespace, name: str, file=None) -> None:
    """The trace, then the plot (the slower) of a run, whole or stopped early, that the flags
    ask for."""
    from .plots import summary_figure

    if args.out:
        res.trace.save(args.out)
        print(f"{'trace':12s}{Path(args.out).resolve()}", file=file)
    if args.plot:
        scn = res.scenario
        summary_figure(
            res.trace,
            args.vehicle,
            args.plot,
            title=f"{args.vehicle} {name}, {args.method}: {scn.description}",
            window=res.window,
            **scn.scenery,
        )
        print(f"{'plot':12s}{Path(args.plot).resolve()}", file=file)
