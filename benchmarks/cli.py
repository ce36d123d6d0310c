"""The ``nmpc`` command line: solve library problems, run closed loops, benchmark methods."""

from __future__ import annotations

import argparse
import sys

import numpy as np


def _solver_options(items: list[str]) -> dict:
    """['max_iter=100', 'tol=1e-8'] -> {'max_iter': 100, 'tol': 1e-08}."""
    from transcription.base import parse_spec

    return parse_spec("x:" + ",".join(items))[1] if items else {}


def solve_exact(ocp, spec: str, x0=None) -> int:
    """``nmpc solve --method hjb|pontryagin``: the seeds' exact methods where they apply."""
    from ocp.hjb import solve_ocp
    from ocp.pontryagin import solve_indirect
    from transcription import solve
    from transcription.base import parse_spec

    name, opts = parse_spec(spec)
    if name == "hjb":
        sol = solve_ocp(ocp, **opts)
        x0 = ocp.compile().x0 if x0 is None else x0
        print(f"method      HJB value iteration on {'x'.join(str(g.size) for g in sol.grid)} "
              f"nodes, {sol.controls.shape[0]} controls, dt {sol.dt:g} s")
        print(f"iterations  {sol.iterations} (converged: {sol.converged})")
        if x0 is not None:
            print(f"V(x0)       {float(sol.value(x0)):.6g}")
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
    return 0 if sol.success else 1


def cmd_solve(args: argparse.Namespace) -> int:
    from ocp.library import get_problem
    from transcription import get_method, resimulate, solve

    ocp = get_problem(args.problem)
    x0 = ocp.meta.get("x0") if ocp.x0_parametric else None
    if args.method.split(":")[0] in ("hjb", "pontryagin"):
        print(f"problem     {args.problem}: {ocp.meta.get('description', '')}")
        return solve_exact(ocp, args.method, x0)
    N = args.N or ocp.meta.get("N", 50)
    method = get_method(args.method, N=N)
    sol = solve(ocp, method, x0=x0, options=_solver_options(args.solver_option))
    print(f"problem     {args.problem}: {ocp.meta.get('description', '')}")
    print(sol.summary())
    if sol.success:
        res = resimulate(sol)
        print(f"re-simulated final-state error {res.final_error:.2e}, "
              f"path violation between nodes {res.path_violation:.2e}")
    if args.plot:
        sol.plot(args.plot)
        print(f"plot        {args.plot}")
    return 0 if sol.success else 1


def cmd_list(args: argparse.Namespace) -> int:
    from ocp.library import PROBLEMS, get_problem
    from transcription import METHODS

    print("problems:")
    for name in sorted(PROBLEMS):
        print(f"  {name:28s} {get_problem(name).meta.get('description', '')}")
    print("methods:")
    for name, cls in sorted(METHODS.items()):
        print(f"  {name:28s} {(cls.__doc__ or '').strip().splitlines()[0]}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="nmpc", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("solve", help="solve a library problem with one transcription")
    p.add_argument("problem")
    p.add_argument("--method", default="multiple_shooting",
                   help="name[:key=value,...], e.g. collocation:degree=3,scheme=radau; "
                        "or the exact methods hjb[:nodes=101] and pontryagin")
    p.add_argument("-N", type=int, default=None, help="number of intervals")
    p.add_argument("--plot", default=None, help="save a plot to this file")
    p.add_argument("--solver-option", action="append", default=[], metavar="KEY=VALUE")
    p.set_defaults(func=cmd_solve)
    p = sub.add_parser("list", help="list problems and methods")
    p.set_defaults(func=cmd_list)
    from sims.cli import add_sim_parser

    from .bench_cli import add_bench_parser

    add_sim_parser(sub)
    add_bench_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    np.set_printoptions(precision=4, suppress=True)
    try:
        return args.func(args)
    except (ValueError, TypeError) as err:
        print(f"nmpc: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
