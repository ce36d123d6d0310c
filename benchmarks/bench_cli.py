"""``nmpc bench``: run a benchmark matrix, print the tables, write JSON, CSV, plots, a report.

Method specs contain commas (``collocation:degree=3,scheme=radau``), so several specs in one
``--methods`` are separated by semicolons, or the flag is repeated::

    nmpc bench --problems cartpole_swingup,bryson_denham --N 10,20,50 \\
        --methods "collocation:degree=3,scheme=radau;polynomial:order=5,segments=5" \\
        --methods multiple_shooting --out results.json --plot results.png

Without ``--problems`` and ``--scenarios`` the default matrix (or ``--quick``'s) runs; with
either, only what is named runs. ``--list`` shows problems, scenarios and methods.
"""

from __future__ import annotations

import argparse
import inspect
import shlex
import sys

from .cells import BASELINE

_LIST_OPTIONS = ("problems", "scenarios", "methods", "loop_methods", "N")


def add_bench_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``bench`` subcommand to an ``add_subparsers()`` object."""
    p = subparsers.add_parser(
        "bench", help="benchmark transcriptions open and closed loop",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--list", action="store_true", help="list problems, scenarios and methods")
    p.add_argument("--quick", action="store_true",
                   help="the smoke matrix: every transcription on four problems, P3 and the "
                        "MuJoCo car in closed loop (about a minute on two cores)")
    p.add_argument("--problems", action="append", metavar="A,B",
                   help="open-loop problems, comma-separated (repeatable)")
    p.add_argument("--scenarios", action="append", metavar="A,B",
                   help="closed-loop scenarios, comma-separated (repeatable): quadrotor_hover, "
                        "car_circle (PROBLEMS.md's model plants), mujoco:VEHICLE/NAME")
    p.add_argument("--methods", action="append", metavar="SPEC;SPEC",
                   help="transcription specs name[:key=value,...], separated by ';' "
                        "(repeatable)")
    p.add_argument("--loop-methods", action="append", metavar="SPEC;SPEC",
                   help="closed-loop methods (default: --methods)")
    p.add_argument("--N", action="append", metavar="10,20,50",
                   help="open-loop numbers of intervals (default 10,20,50; --quick: each "
                        "problem's own)")
    p.add_argument("--loop-N", type=int, default=None,
                   help="closed-loop horizon intervals (default: each scenario's own)")
    p.add_argument("--repeat", type=int, default=None,
                   help="timed solves after one warm-up (default 5, --quick 3)")
    p.add_argument("--solver-option", action="append", default=[], metavar="KEY=VALUE",
                   help="an Ipopt option for every cell (repeatable)")
    p.add_argument("--period", type=float, default=None,
                   help="control period [s] a closed-loop step must meet (default: its dt)")
    p.add_argument("--seed", type=int, default=0, help="seed of every cell (default 0)")
    p.add_argument("--no-baseline", action="store_true",
                   help="leave out the plain-CasADi baseline cells")
    p.add_argument("--tol", type=float, default=None,
                   help="accuracy error a best cell may have (default 1e-2)")
    p.add_argument("--out", metavar="results.json", help="write the results (and .csv next to it)")
    p.add_argument("--plot", metavar="results.png", help="write the plots in one figure")
    p.add_argument("--report", metavar="results.md",
                   help="write a markdown report with tables and plots (PNGs next to it)")
    p.add_argument("--jobs", type=int, default=1, help="parallel workers (default 1)")
    p.add_argument("--executor", choices=("local", "ray", "dask"), default="local",
                   help="local (a process pool when --jobs > 1), or the ray / dask extras")
    p.add_argument("--address", default=None,
                   help="ray or dask cluster to use (default: a local single-node cluster)")
    p.set_defaults(func=cmd_bench)
    return p


def _split(values: list[str] | None, sep: str) -> list[str] | None:
    if values is None:
        return None
    return [v.strip() for item in values for v in item.split(sep) if v.strip()]


def _check_methods(specs: list[str]) -> None:
    from transcription import METHODS
    from transcription.base import parse_spec

    for spec in specs:
        name, opts = parse_spec(spec)
        if name == BASELINE:
            if set(opts) - {"transcription"}:
                raise ValueError(f"the baseline takes only transcription=ss|ms|dc, got {spec!r}")
            continue
        if name not in METHODS:
            raise ValueError(f"unknown method {name!r} in {spec!r}; methods: {sorted(METHODS)}")
        allowed = set(inspect.signature(METHODS[name].__init__).parameters) - {"self", "N"}
        unknown = sorted(set(opts) - allowed)
        if unknown:
            raise ValueError(f"{name} has no option(s) {unknown}; options: {sorted(allowed)}")


def _check_names(problems: list[str], scenarios: list[str]) -> None:
    from .problems import problem_names, scenario_names

    for kind, names, known in (("problem", problems, problem_names()),
                               ("scenario", scenarios, scenario_names())):
        bad = [n for n in names if n not in known]
        if bad:
            raise ValueError(f"unknown {kind}(s) {bad}; choose from {known}")


def matrix_from_args(args: argparse.Namespace) -> list[dict]:
    """The cell specs the arguments ask for."""
    from transcription.base import parse_spec

    from . import suite

    preset = suite.QUICK if args.quick else suite.FULL
    problems = _split(args.problems, ",")
    scenarios = _split(args.scenarios, ",")
    if problems is None and scenarios is None:
        problems, scenarios = preset["problems"], preset["scenarios"]
    problems, scenarios = problems or [], scenarios or []
    methods = _split(args.methods, ";") or preset["methods"]
    loop_methods = _split(args.loop_methods, ";") or (
        methods if args.methods else preset["loop_methods"] or methods)
    Ns = [int(n) for n in _split(args.N, ",")] if args.N else preset["Ns"]
    if any(n is not None and n < 1 for n in Ns):
        raise ValueError(f"--N must be positive integers, got {Ns}")
    repeat = args.repeat if args.repeat is not None else preset["repeat"]
    if repeat < 1:
        raise ValueError(f"--repeat must be at least 1, got {repeat}")
    _check_methods(methods + loop_methods)
    _check_names(problems, scenarios)
    options = parse_spec("x:" + ",".join(args.solver_option))[1] if args.solver_option else {}
    return suite.build_matrix(problems, methods, Ns, scenarios, loop_methods, args.loop_N,
                              repeat, options, args.seed, args.period, not args.no_baseline)


def command_line(args: argparse.Namespace) -> str:
    """The canonical command that reproduces the matrix (recorded in the results)."""
    parts = ["nmpc", "bench"]
    if args.quick:
        parts.append("--quick")
    for key in _LIST_OPTIONS:
        for value in getattr(args, key) or []:
            parts += [f"--{key.replace('_', '-')}", value]
    for key in ("loop_N", "repeat", "period", "tol", "out", "plot", "report", "address"):
        if getattr(args, key) is not None:
            parts += [f"--{key.replace('_', '-')}", str(getattr(args, key))]
    for item in args.solver_option:
        parts += ["--solver-option", item]
    if args.seed:
        parts += ["--seed", str(args.seed)]
    if args.no_baseline:
        parts.append("--no-baseline")
    if args.jobs != 1:
        parts += ["--jobs", str(args.jobs)]
    if args.executor != "local":
        parts += ["--executor", args.executor]
    return shlex.join(parts)


def cmd_list(args: argparse.Namespace) -> int:
    """Print the problems, scenarios, methods and the presets."""
    from transcription import METHODS

    from . import suite
    from .baseline import BASELINE_PROBLEMS
    from .problems import (
        MODEL_SCENARIOS,
        describe_problem,
        describe_scenario,
        problem_names,
        scenario_names,
    )

    print("open-loop problems (--problems):")
    for name in problem_names():
        base = "  [baseline]" if name in BASELINE_PROBLEMS else ""
        print(f"  {name:28s} {describe_problem(name)}{base}")
    print("closed-loop scenarios (--scenarios):")
    for name in scenario_names():
        base = "  [baseline]" if name in MODEL_SCENARIOS else ""
        print(f"  {name:28s} {describe_scenario(name)}{base}")
    print("methods (--methods name[:key=value,...], specs separated by ';'):")
    for name, cls in sorted(METHODS.items()):
        opts = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "N")]
        doc = (cls.__doc__ or "").strip().splitlines()[0]
        print(f"  {name:28s} {doc}\n  {'':28s} options: {', '.join(opts)}")
    print(f"  {BASELINE:28s} plain CasADi multiple shooting written by hand (added to every "
          "problem and scenario marked [baseline]; cartpole_swingup also takes "
          "baseline:transcription=ss|dc)")
    for label, preset in (("--quick", suite.QUICK), ("default", suite.FULL)):
        print(f"{label} matrix: problems {', '.join(preset['problems'])}; N "
              f"{', '.join(str(n or 'own') for n in preset['Ns'])}; methods "
              f"{'; '.join(preset['methods'])}; scenarios {', '.join(preset['scenarios'])} with "
              f"{'; '.join(preset['loop_methods'] or ['the same methods'])}; repeat "
              f"{preset['repeat']}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the matrix with a progress bar, print the tables, write the outputs. Exit 1 if
    a cell raised (a solver failure is a result, not an error)."""
    if args.list:
        return cmd_list(args)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from . import report, suite

    specs = matrix_from_args(args)
    if args.jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
    try:
        suite.require_executor(args.executor)
    except RuntimeError as err:
        print(f"nmpc bench: error: {err}", file=sys.stderr)
        return 2
    console = Console() if sys.stdout.isatty() else Console(width=250)
    progress = Progress(TextColumn("[bold]bench"), BarColumn(), MofNCompleteColumn(),
                        TimeElapsedColumn(), TextColumn("{task.description}"),
                        console=Console(stderr=True), transient=True)
    with progress:
        task = progress.add_task("", total=len(specs))

        def done(result: dict) -> None:
            mark = "" if result["ok"] else " [red]ERROR"
            progress.update(task, advance=1, description=result["id"] + mark)

        doc = suite.run_suite(specs, args.jobs, args.executor, args.address,
                              command_line(args), done)
    tol = report.DEFAULT_TOL if args.tol is None else args.tol
    report.print_tables(doc, tol, console)
    errors = [c for c in doc["cells"] if not c["ok"]]
    for c in errors:
        console.print(f"{c['id']}: {c['error']}", style="red", markup=False)
    written = []
    if args.out:
        written += suite.save(doc, args.out)
    if args.plot:
        path = report.plot(doc, args.plot, tol=tol)
        written += [path] if path else []
    if args.report:
        written += report.markdown(doc, args.report, tol)
    console.print(f"{len(doc['cells'])} cells in {doc['wall_time']:.1f} s"
                  + (f", {len(errors)} raised" if errors else ""))
    for path in written:
        console.print(f"wrote {path}")
    return 1 if errors else 0
