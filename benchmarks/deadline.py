"""The default deadline under disturbances: the longest solve in periods, capped and not.

A 200-step closed loop of the cart-pole swing-up by MPC (multiple shooting, N = 40, dt =
0.05 s, the model plant with CVODES) whose pole is pushed by 6 rad/s every 50 steps, once with
MPC's default deadline (each solve capped at 0.9 dt) and once without a cap (max_time=None,
the baseline, in the same run). Per run: the longest solve and step over the period, the
95th percentile, the steps beyond 1.2 periods, the flagged misses (solve time > period) and
the capped steps, with the machine's load. The claim of issue 12 (must-show 6): with the
default deadline no step's solve exceeds 1.2 periods. The timing depends on the load: run
it on a quiet machine.

    python -m nmpc.benchmarks.deadline [--repeat 3]
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from nmpc.mpc import MPC, ModelPlant, Trace, closed_loop
from nmpc.ocp.library import get_problem

#: the claim: no step's solve beyond this many control periods under the default deadline
LIMIT = 1.2


def pushed_cartpole(steps: int = 200, **options) -> tuple[MPC, Trace]:
    """The controller ('options' passed to MPC) and the trace of the pushed cart-pole run."""
    ocp = get_problem("cartpole_mpc")
    ctrl = MPC(ocp, "multiple_shooting", N=40, dt=0.05, **options)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))

    def push(i: int, _) -> None:
        if i % 50 == 49:
            x = plant.state.copy()
            x[3] += 6.0
            plant.reset(x, plant.t)

    return ctrl, closed_loop(ctrl, plant, steps=steps, callback=push)


def row(name: str, tr: Trace) -> str:
    """One table row of a run: ratios to the period, counts."""
    solve, step = tr.solve_time / tr.period, tr.step_time / tr.period
    s = tr.summary()
    return (
        f"{name:22s} {solve.max():9.2f} {np.percentile(solve, 95):9.2f} {step.max():9.2f} "
        f"{int(np.sum(solve > LIMIT)):7d} {s['deadline_misses']:7d} {s['capped_steps']:7d} "
        f"{np.max(np.abs(tr.x[:, 0])):8.2f}"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m nmpc.benchmarks.deadline", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--repeat", type=int, default=3, help="runs of each controller")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        raise SystemExit("--repeat must be at least 1")
    load0 = os.getloadavg()[0]
    lines, worst = [], []
    for r in range(args.repeat):
        for name, options in (("default deadline", {}), ("no cap (baseline)", {"max_time": None})):
            _, tr = pushed_cartpole(**options)
            lines.append(row(f"{name} #{r + 1}", tr))
            if not options:
                worst.append(float(np.max(tr.solve_time / tr.period)))
    print(
        f"pushed cart-pole, 200 steps of 50 ms, {args.repeat} repeats; load average "
        f"{load0:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    )
    head = ("run", "max solve", "p95 solve", "max step", f">{LIMIT}", "missed", "capped")
    print(f"{head[0]:22s} " + " ".join(f"{h:>9s}" for h in head[1:4]) + " ", end="")
    print(" ".join(f"{h:>7s}" for h in head[4:]) + f" {'max |p|':>8s}")
    print("\n".join(lines))
    median = float(np.median(worst))
    verdict = "meets" if median <= LIMIT else "MISSES"
    print(
        f"default deadline: longest solve {median:.2f} periods (median over repeats), "
        f"{verdict} {LIMIT}"
    )
    return 0 if median <= LIMIT else 1


if __name__ == "__main__":
    raise SystemExit(main())
