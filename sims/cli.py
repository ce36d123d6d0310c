"""``nmpc sim drone|car``: one closed-loop scenario in MuJoCo, its summary, plot, video and trace.

The parser (flags and help) is ``nmpc.cli``'s; ``cmd_sim`` runs the parsed command.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from nmpc.transcription.base import parse_options

if TYPE_CHECKING:
    from .runner import Run
    from .scenarios import Mismatch

VIDEO_FORMATS = (".mp4", ".gif")
TRACE_FORMATS = (".npz", ".csv")
#: video frames per second aimed at; frames are every k-th control step, played in real time
TARGET_FPS = 30.0


def _check_paths(args: argparse.Namespace) -> None:
    """Reject output files whose format is unknown before anything runs."""
    for path, formats, what in (
        (args.video, VIDEO_FORMATS, "video"),
        (args.out, TRACE_FORMATS, "out"),
    ):
        if path is not None and Path(path).suffix.lower() not in formats:
            raise ValueError(f"--{what} must end in one of {formats}, got {path!r}")


def _mismatch_text(m: Mismatch) -> str:
    """The ``Mismatch`` options that differ from their defaults."""
    parts = [
        f"noise std {m.noise:g}" if m.noise else "",
        f"delay {m.delay} steps" if m.delay else "",
        f"wind {tuple(m.wind)} N" if any(m.wind) else "",
        f"payload {m.payload:g} kg" if m.payload else "",
        f"friction x{m.friction:g}" if m.friction != 1.0 else "",
    ]
    return ", ".join(p for p in parts if p) or "none added"


def print_summary(res: Run, method: str, mismatch: Mismatch, estimate: bool) -> None:
    """Print the headline numbers of a ``sims.runner.Run`` (tracking, constraints, solver,
    model error, outcome)."""
    import numpy as np

    from .runner import prediction_error

    scn, tr = res.scenario, res.trace
    s = tr.summary()
    ctrl = getattr(res.controller, "mpc", res.controller)
    dt = float(tr.t[1] - tr.t[0])
    pe = prediction_error(res)
    unit = 1e3 if res.rmse() < 0.1 else 1.0
    u = "mm" if unit == 1e3 else "m"
    rows = [
        ("scenario", f"{scn.vehicle} {scn.name}: {scn.description}"),
        (
            "controller",
            f"{method}, N = {ctrl.method.N}, dt = {dt:g} s ({1 / dt:.0f} Hz), "
            f"horizon {ctrl.T:.2f} s, "
            + ("offset-free (online disturbance estimate)" if estimate else "plain"),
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
        ("failures", f"{s['failed_steps']} failed steps, {s['fallback_steps']} fallback steps"),
        (
            "model error",
            f"nominal model vs MuJoCo over {pe['horizon']:.2g} s of the applied "
            f"controls: position median {pe['position_median'] * 1e3:.2f} mm, max "
            f"{pe['position_max'] * 1e3:.2f} mm ({pe['windows']} windows)",
        ),
    ]
    if estimate:
        d = res.controller.d
        pd = prediction_error(res, d=d)
        rows.append(
            (
                "disturbance",
                "final estimate d = "
                + np.array2string(d, precision=3, suppress_small=True)
                + f" on the derivatives of states {scn.disturbed}; model with it: position "
                f"median {pd['position_median'] * 1e3:.2f} mm, max "
                f"{pd['position_max'] * 1e3:.2f} mm",
            )
        )
    rows += [("outcome", f"{k}: {v:.4g}") for k, v in res.outcome.items()]
    for key, text in rows:
        print(f"{key:12s}{text}")


def cmd_sim(args: argparse.Namespace) -> int:
    """Run ``nmpc sim``: build the scenario, close the loop, print the summary, write files."""
    _check_paths(args)
    from .plots import summary_figure
    from .render import try_make_recorder
    from .runner import run, video_callback
    from .scenarios import DEFAULT_SCENARIO, Mismatch, build

    name = args.scenario or DEFAULT_SCENARIO[args.vehicle]
    mismatch = Mismatch(
        args.noise, args.delay, tuple(args.wind), args.payload, args.friction, args.seed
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
        recorder, why = try_make_recorder(
            scn.plant.model, args.video, camera=scn.camera, fps=1.0 / (dt * stride)
        )
    try:
        res = run(
            scn,
            args.method,
            args.intervals,
            dt,
            args.duration,
            estimate=not args.no_estimate,
            progress=not args.quiet,
            options=parse_options(args.solver_option),
            verbose=args.verbose,
            callback=video_callback(recorder, stride) if recorder else None,
            solver=args.solver,
            compiled=args.compiled,
        )
    finally:
        if recorder is not None:
            recorder.close()
    print_summary(res, args.method, mismatch, not args.no_estimate)
    if args.video:
        if recorder is None:
            print(f"{'video':12s}not written: {why}")
        else:
            print(
                f"{'video':12s}{Path(args.video).resolve()} ({recorder.frames_written} frames, "
                f"{recorder.fps:.0f} fps, rendered at {recorder.render_rate:.0f} frames/s)"
            )
    if args.plot:
        summary_figure(
            res.trace,
            args.vehicle,
            args.plot,
            title=f"{args.vehicle} {name}, {args.method}: {scn.description}",
            **scn.scenery,
        )
        print(f"{'plot':12s}{Path(args.plot).resolve()}")
    if args.out:
        res.trace.save(args.out)
        print(f"{'trace':12s}{Path(args.out).resolve()}")
    return 0
