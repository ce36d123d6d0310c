"""Per-step MPC timing of every backend on the quadrotor (P2) and the car (P3).

Each backend closes the loop of benchmarks/PROBLEMS.md (RK4 model plant, 100 and 200 steps) and
the table shows, per step, the solver time (median and 95th percentile), the Python overhead outside
the solver (step time - solve time: parameters, warm-start shift, unpacking) and the whole
step, next to the plain-CasADi baseline. Run it serially on a quiet machine::

    python -m nmpc.benchmarks.mpc_timing [--methods "SPEC;SPEC"] [--scenarios car_circle] [--N 20]
"""

from __future__ import annotations

import argparse
import sys

from .cells import BASELINE, make_spec, run_cell
from .suite import FULL

COLUMNS = [
    "scenario",
    "method",
    "N",
    "solve med",
    "solve p95",
    "overhead med",
    "overhead p95",
    "step med",
    "step p95",
    "iter med",
    "failed",
    "x base",
]


def timing_rows(scenarios: list[str], methods: list[str], N: int | None) -> list[list[str]]:
    """One closed loop per scenario and method (and the baseline); times in ms."""
    rows = []
    for scenario in scenarios:
        results = [
            run_cell(make_spec("closed_loop", scenario, m, N=N)) for m in [*methods, BASELINE]
        ]
        base = results[-1]["timing"].get("step_time_median") if results[-1]["ok"] else None
        for r in results:
            if not r["ok"]:
                rows.append(
                    [scenario, r["spec"]["method"], "-", r["error"][:50]]
                    + [""] * (len(COLUMNS) - 4)
                )
                continue
            t, m = r["timing"], r["metrics"]
            ms = [
                f"{1e3 * t[k]:.2f}"
                for k in (
                    "solve_time_median",
                    "solve_time_p95",
                    "overhead_median",
                    "overhead_p95",
                    "step_time_median",
                    "step_time_p95",
                )
            ]
            rows.append(
                [
                    scenario,
                    r["spec"]["method"],
                    str(m["N"]),
                    *ms,
                    f"{m['iterations_median']:g}",
                    str(m["failed_steps"]),
                    f"{t['step_time_median'] / base:.2f}" if base else "-",
                ]
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    from rich.console import Console
    from rich.table import Table

    parser = argparse.ArgumentParser(
        prog="python -m nmpc.benchmarks.mpc_timing", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--methods", default=";".join(FULL["methods"]), help="transcription specs separated by ';'"
    )
    parser.add_argument("--scenarios", default="quadrotor_hover,car_circle")
    parser.add_argument("--N", type=int, default=None, help="horizon intervals (default 20)")
    args = parser.parse_args(argv)
    methods = [m.strip() for m in args.methods.split(";") if m.strip()]
    rows = timing_rows([s.strip() for s in args.scenarios.split(",")], methods, args.N)
    table = Table(
        title="per-step MPC timing in ms (x base: median step time over the "
        "plain-CasADi baseline's)",
        title_justify="left",
    )
    for col in COLUMNS:
        table.add_column(col, justify="left" if col in ("scenario", "method") else "right")
    for row in rows:
        table.add_row(*row)
    Console(width=None if sys.stdout.isatty() else 200).print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
