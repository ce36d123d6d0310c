"""``nmpc solve`` and ``nmpc list``: library problems by a transcription or an exact method."""

from __future__ import annotations

import argparse
import inspect
import re

import numpy as np

#: the exact methods of ``nmpc solve --method``, with where each applies
EXACT_METHODS: dict[str, str] = {
    "hjb": "semi-Lagrangian HJB value iteration on a grid (nmpc.ocp.hjb): 1 to 3 states, "
    "bounded controls, no path constraints; a fixed horizon with a terminal cost, or "
    "minimum time to a fixed final state; dt follows the grid, and an error estimate from "
    "the grid coarsened by 2 is printed",
    "pontryagin": "the minimum principle as a boundary value problem (nmpc.ocp.pontryagin): "
    "a closed-form minimiser of H in u (quadratic, smooth convex or bang-bang), "
    "fixed initial state, no path constraints",
}


#: relative HJB error estimate above which nmpc solve warns
HJB_WARN = 0.02


def _refuse(args: argparse.Namespace, method: str, flags: dict[str, object]) -> None:
    """A flag given for a method it does not apply to is an error naming the flag."""
    for flag, value in flags.items():
        if value:
            raise ValueError(
                f"{flag} does not apply to --method {method}: the exact methods "
                "take their options in the spec, for example hjb:nodes=121"
            )


def solve_exact(ocp, args: argparse.Namespace, x0=None) -> int:
    """``nmpc solve --method hjb|pontryagin``: the seeds' exact methods where they apply."""
    from .ocp.hjb import solve_ocp
    from .ocp.pontryagin import solve_indirect
    from .transcription import solve
    from .transcription.base import parse_spec

    name, opts = parse_spec(args.method)
    _refuse(
        args,
        name,
        {
            "-N/--intervals": args.intervals is not None,
            "--solver": args.solver != "ipopt",
            "--compiled": args.compiled,
            "--solver-option": args.solver_option,
            "--out": args.out,
        },
    )
    if name == "hjb":
        sol = solve_ocp(ocp, **opts)
        x0 = ocp.compile().x0 if x0 is None else x0
        print(
            f"method      HJB value iteration on {'x'.join(str(g.size) for g in sol.grid)} "
            f"nodes, {sol.controls.shape[0]} controls, dt {sol.dt:g} s"
        )
        print(f"iterations  {sol.iterations} (converged: {sol.converged})")
        if x0 is not None:
            value = float(sol.value(x0))
            print(f"V(x0)       {value:.6g}")
            if sol.error_estimate is not None:
                rel = sol.error_estimate / max(abs(value), 1e-12)
                print(
                    f"error       {sol.error_estimate:.2g} ({100 * rel:.2g} %), estimated "
                    "against the grid coarsened by 2"
                )
                if rel > HJB_WARN:
                    print(
                        f"warning     the error estimate exceeds {100 * HJB_WARN:g} % of V(x0): "
                        "refine the grid (hjb:nodes=...) or choose the box (hjb:box=...)"
                    )
        if args.plot:
            sol.plot(args.plot, title=f"{ocp.name}: HJB value function and policy")
            print(f"plot        {args.plot}")
        return 0
    guess = solve(ocp, "collocation", N=20, x0=x0)
    sol = solve_indirect(ocp, guess=guess if guess.success else None, x0=x0, **opts)
    print(f"method      {sol.method}")
    print(f"status      {sol.status} ({'success' if sol.success else 'FAILED'})")
    print(f"objective   {sol.objective:.10g}")
    print(f"final time  {sol.T:.10g} s")
    if sol.switch_times.size:
        print(f"switches    {np.array2string(sol.switch_times, precision=6)}")
    print(f"residual    {sol.residual:.2e}")
    if args.plot:
        sol.plot(args.plot, title=f"{ocp.name}: Pontryagin, J = {sol.objective:.6g}")
        print(f"plot        {args.plot}")
    return 0 if sol.success else 1


def cmd_solve(args: argparse.Namespace) -> int:
    """Solve one library problem; print the summary (exit 1 if the solver failed)."""
    from .ocp.library import get_problem
    from .transcription import get_method, get_solver, resimulate, solve
    from .transcription.outputs import figure_formats, output_path
    from .transcription.solvers import parse_solver_options

    if args.plot is not None:
        output_path(args.plot, "--plot", figure_formats())
    if args.out is not None:
        output_path(args.out, "--out", (".npz", ".json"))
    ocp = get_problem(args.problem)
    x0 = ocp.meta.get("x0") if ocp.x0_parametric else None
    if args.method.split(":")[0] in EXACT_METHODS:
        print(f"problem     {args.problem}: {ocp.meta.get('description', '')}")
        return solve_exact(ocp, args, x0)
    N = args.intervals if args.intervals is not None else ocp.meta.get("N", 50)
    method = get_method(args.method, N=N)
    solver = get_solver(args.solver, **parse_solver_options(args.solver_option, [args.solver]))
    sol = solve(ocp, method, x0=x0, solver=solver, compiled=args.compiled, verbose=args.verbose)
    print(f"problem     {args.problem}: {ocp.meta.get('description', '')}")
    print(sol.summary())
    if sol.success:
        res = resimulate(sol)
        print(
            f"re-simulated final-state error {res.final_error:.2e}, "
            f"path violation between nodes {res.path_violation:.2e}"
        )
    if args.plot:
        sol.plot(args.plot)
        print(f"plot        {args.plot}")
    if args.out:
        sol.save(args.out)
        print(f"solution    {args.out}")
    return 0 if sol.success else 1


def listing() -> dict[str, dict[str, str]]:
    """Everything a subcommand accepts, by kind, with a line about each."""
    from .benchmarks.problems import describe_scenario, scenario_names
    from .ocp.library import PROBLEMS, get_problem
    from .sims.scenarios import SCENARIOS
    from .transcription import METHODS, SOLVERS

    def first_line(obj) -> str:
        """The docstring's first clause, without markup."""
        text = " ".join((inspect.getdoc(obj) or "").split("\n\n")[0].split()).replace("``", "")
        return re.split(r"(?<=\.) |; |: ", text, maxsplit=1)[0].rstrip(".") + "."

    methods = {}
    for name, cls in sorted(METHODS.items()):
        opts = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "N")]
        methods[name] = f"{first_line(cls)} Options: {', '.join(opts)}."
    return {
        "problems (nmpc solve PROBLEM, nmpc bench --problems)": {
            name: get_problem(name).meta.get("description", "") for name in sorted(PROBLEMS)
        },
        "MuJoCo scenarios (nmpc sim VEHICLE --scenario NAME)": {
            f"{v} {n}": first_line(fn)
            for v in sorted(SCENARIOS)
            for n, fn in sorted(SCENARIOS[v].items())
        },
        "closed-loop benchmark scenarios (nmpc bench --scenarios)": {
            name: describe_scenario(name) for name in scenario_names()
        },
        "transcriptions (--method NAME[:key=value,...])": methods,
        "solvers (--solver NAME[:key=value,...])": {
            name: first_line(cls) for name, cls in sorted(SOLVERS.items())
        },
        "exact methods (nmpc solve --method NAME[:key=value,...])": dict(EXACT_METHODS),
    }


def cmd_list(args: argparse.Namespace) -> int:
    """Print ``listing()``, one entry a line."""
    import shutil
    import textwrap

    width = max(60, min(shutil.get_terminal_size().columns, 120))
    for kind, entries in listing().items():
        print(f"{kind}:")
        pad = max(len(n) for n in entries) + 4
        for name, text in entries.items():
            lines = textwrap.wrap(text, width - pad) or [""]
            print(f"  {name:{pad - 2}s}{lines[0]}")
            for line in lines[1:]:
                print(" " * pad + line)
    return 0
