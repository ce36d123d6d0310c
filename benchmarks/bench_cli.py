"""``nmpc bench``: run a benchmark matrix, print the tables, write JSON, CSV, plots, a report.

The parser (flags and help) is ``nmpc.cli``'s; ``cmd_bench`` runs the parsed command.
"""

from __future__ import annotations

import argparse
import datetime as dt
import inspect
import os
import shlex
import signal
import sys
from pathlib import Path

from nmpc.transcription.interrupt import Interrupted, interruptible
from nmpc.transcription.outputs import figure_formats, output_path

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


def _outputs(args: argparse.Namespace) -> tuple[Path | None, Path | None, Path | None]:
    """--out, --plot and --report checked before any cell runs (directories created)."""
    out = None if args.out is None else output_path(args.out, "--out", (".json",))
    plot = None if args.plot is None else output_path(args.plot, "--plot", figure_formats())
    md = None if args.report is None else output_path(args.report, "--report", (".md",))
    return out, plot, md


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the matrix with a progress bar, print the tables, write the outputs. Exit 1 if
    a cell raised (a solver failure is a result, not an error); 130 or 143 when SIGINT or
    SIGTERM stopped the run (the finished cells are in the journal and the --out document)."""
    if args.list:
        return cmd_list(args)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from . import report, suite

    specs = matrix_from_args(args)
    if args.wide and args.columns:
        raise ValueError("give --wide or --columns, not both")
    names = None if args.columns is None else _split([args.columns], ",")
    if names == []:
        raise ValueError(f"--columns needs at least one column key, got {args.columns!r}")
    columns = "wide" if args.wide else names
    report.table_columns(columns)  # a named error for an unknown column, before any cell runs
    try:
        suite.require_executor(args.executor)
    except RuntimeError as err:
        print(f"nmpc bench: error: {err}", file=sys.stderr)
        return 2
    out, plot, md = _outputs(args)
    finished, kept = {}, []
    journal_file = suite.journal_path(out) if out else args.resume
    if args.resume is not None:
        kept = suite.read_journal(args.resume)
        finished = suite.finished_cells(specs, kept)
        if Path(journal_file).resolve() != Path(args.resume).resolve():
            kept = list(finished.values())  # a new journal starts with this matrix's cells
    # a terminal's width, or COLUMNS; piped without COLUMNS, wide enough for every column
    wide_pipe = not sys.stdout.isatty() and "COLUMNS" not in os.environ
    console = Console(width=250) if wide_pipe else Console()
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
    if finished:
        console.print(f"resuming: {len(finished)} of {len(specs)} cells done in {args.resume}")
    journal = None if journal_file is None else suite.Journal(journal_file, kept)
    new: list[dict] = []
    env = suite.environment()  # read now: an interrupted run writes its document at once
    start = dt.datetime.now(dt.timezone.utc)
    try:
        with interruptible(signal.SIGINT, signal.SIGTERM), progress:
            task = progress.add_task("", total=len(specs), completed=len(finished))

            def done(result: dict) -> None:
                if journal is not None:
                    journal.append(result)
                new.append(result)
                mark = "" if result["ok"] else " [red]ERROR"
                progress.update(task, advance=1, description=result["id"] + mark)
                if args.verbose:
                    console.print(
                        f"done {result['id']}" + ("" if result["ok"] else " (raised)"),
                        markup=False,
                    )

            doc = suite.run_suite(
                specs, args.jobs, args.executor, args.address, command_line(args), done, finished
            )
    except Interrupted as stop:
        cells = suite.in_matrix_order(specs, [*finished.values(), *new])
        doc = suite.document(
            cells, start, command_line(args), args.jobs, args.executor, stop.args[0], env
        )
        written = suite.save(doc, out) if out else []
        print(
            f"nmpc bench: {stop.args[0]}: stopped after {len(cells)} of {len(specs)} cells"
            + (f"; resume with --resume {journal_file}" if journal_file else ""),
            file=sys.stderr,
        )
        for path in [*written, *([journal_file] if journal_file else [])]:
            print(f"wrote {path}", file=sys.stderr)
        return stop.exit_status
    finally:
        if journal is not None:
            journal.close()
    tol = report.DEFAULT_TOL if args.tol is None else args.tol
    report.print_tables(doc, tol, console, columns)
    errors = [c for c in doc["cells"] if not c["ok"]]
    for c in errors:
        console.print(f"{c['id']}: {c['error']}", style="red", markup=False)
    written = [journal_file] if journal_file else []
    if out:
        written += suite.save(doc, out)
    if plot:
        path = report.plot(doc, plot, tol=tol)
        written += [path] if path else []
    if md:
        written += report.markdown(doc, md, tol)
    console.print(
        f"{len(doc['cells'])} cells in {doc['wall_time']:.1f} s"
        + (f" ({len(finished)} resumed)" if finished else "")
        + (f", {len(errors)} raised" if errors else "")
    )
    for path in written:
        console.print(f"wrote {path}")
    return 1 if errors else 0
