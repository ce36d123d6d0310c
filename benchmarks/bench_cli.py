"""``nmpc bench``: run a benchmark matrix, print the tables, write JSON, CSV, plots, a report.

The parser (flags and help) is ``nmpc.cli``'s; ``cmd_bench`` runs the parsed command.
"""

from __future__ import annotations

import argparse
import inspect
import shlex
import sys

from .cells import BASELINE

_LIST_OPTIONS = ("problems", "scenarios", "method", "loop_method", "solver", "intervals")


def _split(values: list[str] | None, sep: str) -> list[str] | None:
    if values is None:
        return None
    return [v.strip() for item in values for v in item.split(sep) if v.strip()]


def _check_methods(specs: list[str]) -> None:
    from nmpc.transcription import METHODS
    from nmpc.transcription.base import parse_spec

    for spec in specs:
        name, opts = parse_spec(spec)
        if name == BASELINE:
            if set(opts) - {"transcription", "solver"} or opts.get("solver", "ipopt") not in (
                "ipopt",
                "fatrop",
            ):
                raise ValueError(
                    "the baseline takes only transcription=ss|ms|dc and solver=ipopt|fatrop, "
                    f"got {spec!r}"
                )
            continue
        if name not in METHODS:
            raise ValueError(f"unknown method {name!r} in {spec!r}; methods: {sorted(METHODS)}")
        allowed = set(inspect.signature(METHODS[name].__init__).parameters) - {"self", "N"}
        unknown = sorted(set(opts) - allowed)
        if unknown:
            raise ValueError(f"{name} has no option(s) {unknown}; options: {sorted(allowed)}")


def _check_names(problems: list[str], scenarios: list[str]) -> None:
    from .problems import problem_names, scenario_names

    for kind, names, known in (
        ("problem", problems, problem_names()),
        ("scenario", scenarios, scenario_names()),
    ):
        bad = [n for n in names if n not in known]
        if bad:
            raise ValueError(f"unknown {kind}(s) {bad}; choose from {known}")


def matrix_from_args(args: argparse.Namespace) -> list[dict]:
    """The cell specs the arguments ask for."""
    from nmpc.transcription import get_solver
    from nmpc.transcription.solvers import parse_solver_options

    from . import suite

    preset = suite.QUICK if args.quick else suite.FULL
    problems = _split(args.problems, ",")
    scenarios = _split(args.scenarios, ",")
    if problems is None and scenarios is None:
        problems, scenarios = preset["problems"], preset["scenarios"]
    problems, scenarios = problems or [], scenarios or []
    methods = _split(args.method, ";") or preset["methods"]
    loop_methods = _split(args.loop_method, ";") or (
        methods if args.method else preset["loop_methods"] or methods
    )
    Ns = [int(n) for n in _split(args.intervals, ",")] if args.intervals else preset["Ns"]
    if any(n is not None and n < 1 for n in Ns):
        raise ValueError(f"-N/--intervals must be positive integers, got {Ns}")
    repeat = args.repeat if args.repeat is not None else preset["repeat"]
    if repeat < 1:
        raise ValueError(f"--repeat must be at least 1, got {repeat}")
    _check_methods(methods + loop_methods)
    _check_names(problems, scenarios)
    solvers = _split(args.solver, ";") or ["ipopt"]
    options = parse_solver_options(args.solver_option, solvers)
    for solver in solvers:  # a named error for a bad spec or option, before any cell runs
        get_solver(solver, **options)
    return suite.build_matrix(
        problems,
        methods,
        Ns,
        scenarios,
        loop_methods,
        args.loop_intervals,
        repeat,
        options,
        args.seed,
        args.period,
        not args.no_baseline,
        solvers,
        args.compiled,
    )


def command_line(args: argparse.Namespace) -> str:
    """The canonical command that reproduces the matrix (recorded in the results)."""
    parts = ["nmpc", "bench"]
    if args.quick:
        parts.append("--quick")
    for key in _LIST_OPTIONS:
        for value in getattr(args, key) or []:
            parts += [f"--{key.replace('_', '-')}", value]
    for key in ("loop_intervals", "repeat", "period", "tol", "out", "plot", "report", "address"):
        if getattr(args, key) is not None:
            parts += [f"--{key.replace('_', '-')}", str(getattr(args, key))]
    for item in args.solver_option:
        parts += ["--solver-option", item]
    if args.seed:
        parts += ["--seed", str(args.seed)]
    if args.compiled:
        parts.append("--compiled")
    if args.no_baseline:
        parts.append("--no-baseline")
    if args.jobs != 1:
        parts += ["--jobs", str(args.jobs)]
    if args.executor != "local":
        parts += ["--executor", args.executor]
    return shlex.join(parts)


def cmd_list(args: argparse.Namespace) -> int:
    """Print the problems, scenarios, methods and the presets."""
    from nmpc.transcription import METHODS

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
    print("methods (--method name[:key=value,...], specs separated by ';'):")
    for name, cls in sorted(METHODS.items()):
        opts = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "N")]
        doc = (cls.__doc__ or "").strip().splitlines()[0]
        print(f"  {name:28s} {doc}\n  {'':28s} options: {', '.join(opts)}")
    print(
        f"  {BASELINE:28s} plain CasADi multiple shooting written by hand (added to every "
        "problem and scenario marked [baseline]; cartpole_swingup also takes "
        "baseline:transcription=ss|dc; closed loops with a fatrop solver also get "
        "baseline:solver=fatrop, fatrop with JIT-compiled functions)"
    )
    from nmpc.transcription import SOLVERS

    print("solvers (--solver name[:key=value,...], specs separated by ';'):")
    for name, cls in sorted(SOLVERS.items()):
        print(f"  {name:28s} {(cls.__doc__ or '').strip().splitlines()[0]}")
    for label, preset in (("--quick", suite.QUICK), ("default", suite.FULL)):
        print(
            f"{label} matrix: problems {', '.join(preset['problems'])}; N "
            f"{', '.join(str(n or 'own') for n in preset['Ns'])}; methods "
            f"{'; '.join(preset['methods'])}; scenarios {', '.join(preset['scenarios'])} with "
            f"{'; '.join(preset['loop_methods'] or ['the same methods'])}; repeat "
            f"{preset['repeat']}"
        )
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
    progress = Progress(
        TextColumn("[bold]bench"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.description}"),
        console=Console(stderr=True),
        transient=True,
        disable=args.quiet,
    )
    with progress:
        task = progress.add_task("", total=len(specs))

        def done(result: dict) -> None:
            mark = "" if result["ok"] else " [red]ERROR"
            progress.update(task, advance=1, description=result["id"] + mark)
            if args.verbose:
                console.print(
                    f"done {result['id']}" + ("" if result["ok"] else " (raised)"), markup=False
                )

        doc = suite.run_suite(
            specs, args.jobs, args.executor, args.address, command_line(args), done
        )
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
    console.print(
        f"{len(doc['cells'])} cells in {doc['wall_time']:.1f} s"
        + (f", {len(errors)} raised" if errors else "")
    )
    for path in written:
        console.print(f"wrote {path}")
    return 1 if errors else 0
