"""The nmpc command line: solve library problems, run MuJoCo closed loops, benchmark methods.

One set of conventions across the subcommands:

    -N, --intervals       horizon intervals (bench: a comma-separated list)
    --method SPEC         a transcription name[:key=value,...] (bench: repeatable, ';'-separated)
    --solver SPEC         ipopt, fatrop or sqp[:key=value,...] (bench: repeatable, ';'-separated)
    --compiled            compile the NLP functions to C (cached on disk)
    --solver-option K=V   an option of the solver (repeatable)
    --plot FILE           a figure;  --out FILE  the run's data;  --video FILE  a video (sim)
                          (checked before the run; a missing directory is created)
    -v, --verbose         solver output;  -q, --quiet  no progress bar

Old spellings (--horizon, --N, --methods, --trace, --no-progress ...) still
work for one release and print a deprecation warning.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from . import __version__

#: closed-loop scenarios of ``nmpc sim`` (named here so that building the parser does not import
#: MuJoCo; ``tests/test_cli.py`` checks them against ``nmpc.sims.scenarios.SCENARIOS``); the
#: first of each vehicle is its default
SCENARIO_NAMES = {
    "drone": ("figure8", "hover", "point", "obstacle"),
    "car": ("circle", "track", "lane_change"),
}


#: the exit statuses of a run stopped by SIGINT and SIGTERM (128 + the signal)
INTERRUPTED = (130, 143)


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Keep the descriptions' line breaks and examples; show defaults where they are set."""


class DeprecatedAlias(argparse.Action):
    """An old spelling of an option: warns (``FutureWarning``) and stores into the new one."""

    def __init__(self, option_strings, dest, new: str, append: bool = False, **kwargs) -> None:
        self.new, self.append = new, append
        kwargs.setdefault("help", argparse.SUPPRESS)
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        warnings.warn(
            f"{option_string} is deprecated and will be removed in the next release; "
            f"use {self.new}",
            FutureWarning,
            stacklevel=2,
        )
        if self.nargs == 0:
            values = self.const
        if self.append:
            values = [*(getattr(namespace, self.dest, None) or []), values]
        setattr(namespace, self.dest, values)


def _checked(parse, check: str, what: str, **limits):
    """An argparse type: the text through 'parse' (int or float), then through the check of
    nmpc.ocp.validate named 'check' with 'limits'; a usage error naming the flag otherwise
    (argparse prefixes the flag's name). Imported when first used, so that building the
    parser stays light."""

    def convert(text: str):
        from .ocp import validate

        try:
            value = parse(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        try:
            return getattr(validate, check)(value, "", **limits)
        except (TypeError, ValueError) as err:
            raise argparse.ArgumentTypeError(str(err).strip()) from None

    convert.__name__ = what
    return convert


_positive_int = _checked(int, "integer", "a positive integer", minimum=1)
_count = _checked(int, "integer", "a non-negative integer", minimum=0)
_positive = _checked(float, "positive", "a positive number")
_finite = _checked(float, "real", "a finite number")


def _positive_ints(text: str) -> str:
    """A comma-separated list of positive integers ('10,20,50'), checked and kept as text."""
    for item in text.split(","):
        _positive_int(item.strip())
    return text


def _alias(p, old: str, new: str, dest: str, **kwargs) -> None:
    p.add_argument(old, dest=dest, action=DeprecatedAlias, new=new, **kwargs)


def _subparser(sub, name: str, summary: str, description: str, examples: str):
    return sub.add_parser(
        name,
        help=summary,
        description=f"{description}\n\nexamples:\n{examples}",
        formatter_class=_Formatter,
    )


def _common(p, *, method_help: str, intervals_help: str, repeatable: bool = False) -> None:
    """The flags every running subcommand shares, spelled the same way."""
    solver_help = (
        "NLP solver: ipopt (default), fatrop or sqp, optionally name:key=value,... "
        "(for example fatrop:max_iter=50 or sqp:qpsol=hpipm)"
    )
    if repeatable:
        p.add_argument("--method", action="append", metavar="SPEC;SPEC", help=method_help)
        p.add_argument(
            "--solver",
            action="append",
            metavar="SPEC;SPEC",
            help=solver_help + "; several separated by ';' (repeatable)",
        )
        p.add_argument(
            "-N",
            "--intervals",
            action="append",
            type=_positive_ints,
            metavar="10,20,50",
            help=intervals_help,
        )
        _alias(p, "--methods", "--method", "method", append=True, metavar="SPEC;SPEC")
        _alias(
            p,
            "--N",
            "-N/--intervals",
            "intervals",
            append=True,
            type=_positive_ints,
            metavar="10,20,50",
        )
    else:
        p.add_argument("--method", default="multiple_shooting", metavar="SPEC", help=method_help)
        p.add_argument("--solver", default="ipopt", metavar="SPEC", help=solver_help)
        p.add_argument(
            "-N", "--intervals", type=_positive_int, default=None, metavar="N", help=intervals_help
        )
    p.add_argument(
        "--compiled",
        action="store_true",
        help="compile the NLP functions to C with the system compiler (cached on disk, "
        "NMPC_CACHE_DIR)",
    )
    p.add_argument(
        "--solver-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a solver option such as max_iter=100 or tol=1e-8 (repeatable)",
    )
    p.add_argument(
        "--plot",
        metavar="FILE",
        default=None,
        help="write a figure (.png, .pdf, ...); a missing directory of any output file is "
        "created, before the run",
    )
    p.add_argument("-v", "--verbose", action="store_true", help="print the solver's output")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def _solve_parser(sub) -> None:
    p = _subparser(
        sub,
        "solve",
        "solve a library problem once (a transcription or an exact method)",
        "Solve one problem of the library (nmpc list shows them) with a transcription and Ipopt,\n"
        "print the solution's summary and its re-simulation error, or solve it by an exact\n"
        "method (hjb, pontryagin) where that applies.",
        "  nmpc solve cartpole_swingup --method collocation:degree=3,scheme=radau -N 40\n"
        "  nmpc solve cartpole_swingup --solver fatrop --compiled\n"
        "  nmpc solve cartpole_swingup --solver-option max_iter=50 --plot swingup.png\n"
        "  nmpc solve min_time_double_integrator --method pontryagin --plot pmp.png\n"
        "  nmpc solve min_time_double_integrator --method hjb:nodes=121 --plot hjb.png",
    )
    p.add_argument("problem", help="a problem of nmpc list")
    _common(
        p,
        method_help="transcription name[:key=value,...], or hjb[:key=value] or pontryagin",
        intervals_help="number of intervals (default: the problem's own)",
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        default=None,
        help="write the solution: .npz (arrays) or .json (summary and trajectories)",
    )
    p.set_defaults(func=_run_solve)


def _list_parser(sub) -> None:
    p = _subparser(
        sub,
        "list",
        "list the problems, scenarios and methods",
        "List every problem and scenario that a subcommand accepts, the transcriptions with\n"
        "their options, and the exact methods with where each applies.",
        "  nmpc list",
    )
    p.set_defaults(func=_run_list)


def _sim_parser(sub) -> None:
    names = "; ".join(f"{v}: {', '.join(s)}" for v, s in SCENARIO_NAMES.items())
    p = _subparser(
        sub,
        "sim",
        "closed-loop NMPC of a MuJoCo quadrotor or car",
        "Run one scenario in MuJoCo: every control period the estimator folds in what the\n"
        "sensors measure and the controller solves the OCP from the estimate (ahead by the\n"
        "actuation delay); print the summary, and write a figure, a video and the trace. A\n"
        "crash (the scenario's failure conditions) stops the run there, with exit status 1.\n"
        f"Scenarios: {names}.",
        "  nmpc sim drone --scenario figure8 --method collocation -N 20 --plot d.png "
        "--video d.mp4\n"
        "  nmpc sim car --scenario circle --noise position=0.01 --delay 1 --out car.npz\n"
        "  nmpc sim drone --estimator mhe --measure position,attitude --noise position=0.002 "
        "--noise attitude=0.01 --delay 1",
    )
    p.add_argument("vehicle", choices=sorted(SCENARIO_NAMES))
    p.add_argument(
        "--scenario",
        default=None,
        help="scenario name (default: figure8 for the drone, circle for the car)",
    )
    _common(
        p,
        method_help="transcription name[:key=value,...], e.g. collocation:degree=3,scheme=radau",
        intervals_help="number of horizon intervals (default: the scenario's, 20 or 30)",
    )
    _alias(p, "--horizon", "-N/--intervals", "intervals", type=_positive_int, metavar="N")
    p.add_argument(
        "--dt",
        type=_positive,
        default=None,
        help="control period in s, a multiple of the 2 ms physics step (default 0.05)",
    )
    p.add_argument("--duration", type=_positive, default=None, help="simulated seconds")
    p.add_argument("--video", metavar="FILE", default=None, help="write a video (.mp4 or .gif)")
    p.add_argument(
        "--camera",
        choices=("chase", "overview", "top"),
        default="chase",
        help="the video's view: chase (follows the vehicle), overview (the whole scene from "
        "above at an angle) or top (straight down)",
    )
    p.add_argument(
        "--out", metavar="FILE", default=None, help="write the closed-loop trace (.npz or .csv)"
    )
    _alias(p, "--trace", "--out", "out", metavar="FILE")
    _alias(p, "--no-progress", "-q/--quiet", "quiet", nargs=0, const=True)
    p.add_argument("--seed", type=_count, default=0, help="seed of the measurement noise")
    e = p.add_argument_group("state estimation")
    e.add_argument(
        "--estimator",
        default="ekf",
        metavar="none|ekf|mhe",
        help="estimator of the state and the disturbances between the sensors and the "
        "controller (offset-free MPC): none (the controller sees the measured state), ekf, or "
        "mhe, optionally with options such as mhe:window=20",
    )
    _alias(p, "--no-estimate", "--estimator none", "estimator", nargs=0, const="none")
    e.add_argument(
        "--measure",
        action="append",
        metavar="NAME",
        help="a measured quantity of the scenario, e.g. position, attitude, heading (repeatable "
        "or comma-separated; default: all of them, the full state)",
    )
    g = p.add_argument_group("deliberate model mismatch")
    g.add_argument(
        "--noise",
        action="append",
        type=_noise,
        metavar="NAME=STD",
        help="measurement noise std of a measured quantity in its own units, e.g. "
        "position=0.002 (m) or attitude=0.01 (rad) (repeatable); a bare STD (deprecated) is "
        "the std on every state",
    )
    g.add_argument(
        "--delay",
        type=_count,
        default=0,
        help="actuation delay in control periods (the controller compensates it)",
    )
    g.add_argument(
        "--wind",
        type=_finite,
        nargs=3,
        default=(0.0, 0.0, 0.0),
        metavar=("FX", "FY", "FZ"),
        help="constant world force on the vehicle (N)",
    )
    g.add_argument("--payload", type=_finite, default=0.0, help="mass added to the body (kg)")
    g.add_argument("--friction", type=_positive, default=1.0, help="factor on all friction")
    p.set_defaults(func=_run_sim)


def _noise(text: str) -> tuple[str | None, float]:
    """'position=0.002' -> ('position', 0.002); a bare '0.01' -> (None, 0.01), deprecated."""
    name, eq, value = text.rpartition("=")
    try:
        std = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=STD or STD, got {text!r}") from None
    if not 0 <= std < float("inf"):
        raise argparse.ArgumentTypeError(f"a noise std must be >= 0 and finite, got {text!r}")
    if not eq:
        warnings.warn(
            "--noise STD (one std for every state, in mixed units) is deprecated and will be "
            "removed in the next release; use --noise NAME=STD per measured quantity",
            FutureWarning,
            stacklevel=2,
        )
        return None, std
    return name.strip(), std


def _bench_parser(sub) -> None:
    p = _subparser(
        sub,
        "bench",
        "benchmark transcriptions open and closed loop",
        "Run a matrix of problems x methods x N open loop, and scenarios x methods closed loop;\n"
        "print the tables and write JSON, CSV, plots and a markdown report. Method specs contain\n"
        "commas, so several specs in one --method are separated by ';' (or repeat the flag).\n"
        "Without --problems and --scenarios the default matrix (or --quick's) runs; with either,\n"
        "only what is named runs. --list shows problems, scenarios and methods.",
        "  nmpc bench --quick\n"
        "  nmpc bench --problems cartpole_swingup,bryson_denham -N 10,20,50 \\\n"
        "      --method 'collocation:degree=3,scheme=radau;multiple_shooting' --out r.json\n"
        "  nmpc bench --scenarios car_circle --loop-method multiple_shooting --jobs 2",
    )
    p.add_argument("--list", action="store_true", help="list problems, scenarios and methods")
    p.add_argument(
        "--quick",
        action="store_true",
        help="the smoke matrix: every transcription on four problems, P3 and the "
        "MuJoCo car in closed loop",
    )
    p.add_argument(
        "--problems",
        action="append",
        metavar="A,B",
        help="open-loop problems, comma-separated (repeatable)",
    )
    p.add_argument(
        "--scenarios",
        action="append",
        metavar="A,B",
        help="closed-loop scenarios, comma-separated (repeatable): quadrotor_hover, "
        "car_circle (P2 and P3 of benchmarks/PROBLEMS.md), mujoco:VEHICLE/NAME",
    )
    _common(
        p,
        repeatable=True,
        method_help="transcription specs name[:key=value,...], separated by ';' (repeatable)",
        intervals_help="open-loop numbers of intervals (default 10,20,50; --quick: each "
        "problem's own)",
    )
    p.add_argument(
        "--loop-method",
        action="append",
        metavar="SPEC;SPEC",
        help="closed-loop methods (default: --method)",
    )
    _alias(p, "--loop-methods", "--loop-method", "loop_method", append=True, metavar="SPEC;SPEC")
    p.add_argument(
        "--loop-intervals",
        type=_positive_int,
        default=None,
        metavar="N",
        help="closed-loop horizon intervals (default: each scenario's own)",
    )
    _alias(p, "--loop-N", "--loop-intervals", "loop_intervals", type=_positive_int, metavar="N")
    p.add_argument(
        "--repeat",
        type=_positive_int,
        default=None,
        help="timed solves after one warm-up (default 5, --quick 3)",
    )
    p.add_argument(
        "--period",
        type=_positive,
        default=None,
        help="control period [s] a closed-loop step must meet (default: its dt)",
    )
    p.add_argument("--seed", type=_count, default=0, help="seed of every cell")
    p.add_argument(
        "--no-baseline", action="store_true", help="leave out the plain-CasADi baseline cells"
    )
    p.add_argument(
        "--tol",
        type=_positive,
        default=None,
        help="accuracy error a best cell may have (default 1e-2)",
    )
    p.add_argument(
        "--wide",
        action="store_true",
        help="print every column (the default table is a compact one that fits in 100 "
        "columns; JSON, CSV and --report always have everything)",
    )
    p.add_argument(
        "--columns",
        metavar="A,B",
        default=None,
        help="print only these columns, by key: best, problem, scenario, method, N, ok, iter, "
        "objective, viol, final_err, path_viol, accuracy, solve_ms, build_s, x_base, size, nnz, "
        "rmse, cost, fail, step_ms, overhead_ms, misses",
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="write the results (.json, and .csv next to it); each cell is also appended to "
        "FILE's .jsonl (results.json -> results.jsonl) as it finishes",
    )
    p.add_argument(
        "--resume",
        metavar="FILE",
        default=None,
        help="a .jsonl journal of an earlier run of the same matrix: its finished cells are "
        "kept, only the others run",
    )
    p.add_argument(
        "--report",
        metavar="FILE",
        help="write a markdown report with tables and plots (PNGs next to it)",
    )
    p.add_argument("--jobs", type=_positive_int, default=1, help="parallel workers")
    p.add_argument(
        "--executor",
        choices=("local", "ray", "dask"),
        default="local",
        help="local (a process pool when --jobs > 1), or the ray / dask extras",
    )
    p.add_argument(
        "--address",
        "--scheduler",
        dest="address",
        metavar="ADDRESS",
        default=None,
        help="an existing cluster to run on: a dask scheduler (tcp://host:8786) or a ray head "
        "(host:6379); default: a local cluster of --jobs worker processes, started and stopped "
        "here",
    )
    p.set_defaults(func=_run_bench)


def build_parser() -> argparse.ArgumentParser:
    """The ``nmpc`` parser with its subcommands solve, list, sim and bench."""
    parser = argparse.ArgumentParser(
        prog="nmpc",
        formatter_class=_Formatter,
        description=__doc__.split("\n\n", 1)[0] + "\n\nexamples:\n  nmpc list\n"
        "  nmpc solve cartpole_swingup --method collocation\n"
        "  nmpc sim drone --scenario hover --plot hover.png\n  nmpc bench --quick",
    )
    parser.add_argument("--version", action="version", version=f"nmpc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _solve_parser(sub)
    _list_parser(sub)
    _sim_parser(sub)
    _bench_parser(sub)
    return parser


def _run_solve(args: argparse.Namespace) -> int:
    from .commands import cmd_solve

    return cmd_solve(args)


def _run_list(args: argparse.Namespace) -> int:
    from .commands import cmd_list

    return cmd_list(args)


def _run_sim(args: argparse.Namespace) -> int:
    from .sims.cli import cmd_sim

    return cmd_sim(args)


def _run_bench(args: argparse.Namespace) -> int:
    from .benchmarks.bench_cli import cmd_bench

    return cmd_bench(args)


def _format_warning(message, category, filename, lineno, line=None) -> str:
    return f"nmpc: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default: the process's arguments), run the subcommand, return its exit
    status: 0 done, 1 a solve or a cell failed, 2 a usage or input error, 130 or 143 stopped
    by SIGINT or SIGTERM (as the command, argv None, the process exits then at once)."""
    import numpy as np

    formatter, warnings.formatwarning = warnings.formatwarning, _format_warning
    try:
        args = build_parser().parse_args(argv)
    finally:
        warnings.formatwarning = formatter
    np.set_printoptions(precision=4, suppress=True)
    try:
        status = args.func(args)
    except (ValueError, TypeError) as err:
        print(f"nmpc: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:  # Ctrl-C where no subcommand keeps partial results
        print("nmpc: interrupted", file=sys.stderr)
        status = getattr(err, "exit_status", 130)
    if argv is None and status in INTERRUPTED:
        # the process was told to stop and its results are on disk: skip the interpreter's
        # teardown (CasADi's alone takes 0.4 s, a bench's about 1 s)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


if __name__ == "__main__":
    sys.exit(main())
