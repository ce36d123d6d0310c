"""Build time and memory of the single-shooting family against N (issue 10, target 6).

Each case transcribes the cart-pole swing-up (P1, 4 states) with RK4 and 4 substeps per
interval and constructs the Ipopt solver (exact Hessian), in a fresh subprocess, so that
resource.getrusage's peak resident set size (ru_maxrss) is the case's own. The NLP of the
single-shooting family is MX: one call of the interval's SX function per interval. The
'expand' column builds the same NLP with nlpsol's expand=True (the whole chain as one SX
graph, as before), which pays at small N (faster evaluations) but builds a dense exact
Hessian whose cost grows as N^2. Target: single shooting at N = 200 under 5 s and 1 GB.
Run 'python -m nmpc.benchmarks.build_scaling [N ...]'.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

CASES = [
    ("single_shooting", {}),
    ("piecewise_constant", {}),
    ("polynomial", {}),
]
NS = (50, 100, 200, 400)
#: expanded (SX) builds are measured up to this N only: beyond it they take minutes
EXPAND_MAX_N = 100


def build_once(method: str, N: int, expand: bool, options: dict) -> dict:
    """Transcribe P1 and build the solver here; wall time [s] and peak RSS [MB]."""
    import resource
    import time

    from nmpc.ocp.library import get_problem
    from nmpc.transcription import IpoptSolver, get_method

    ocp = get_problem("cartpole_swingup")
    start = time.perf_counter()
    nlp = get_method(method, N=N, substeps=4, **options).transcribe(ocp)
    IpoptSolver(nlp, {"expand": True} if expand else None)
    seconds = time.perf_counter() - start
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux
    return {"seconds": seconds, "peak_rss_mb": rss, "variables": nlp.nw}


def measure(method: str, N: int, expand: bool = False, options: dict | None = None) -> dict:
    """'build_once' in a subprocess (its own peak RSS)."""
    code = (
        "import json, sys; from nmpc.benchmarks.build_scaling import build_once; "
        f"print(json.dumps(build_once({method!r}, {N}, {expand}, {options or {}!r})))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def _interval_count(text: str) -> int:
    """An N argument: a positive integer."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"N must be a positive integer, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"N must be a positive integer, got {n}")
    return n


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m nmpc.benchmarks.build_scaling",
        description="Build time and peak memory of the single-shooting family against N "
        "(the cart-pole, RK4 with 4 substeps, Ipopt built), each case in its own subprocess.",
        epilog="example: python -m nmpc.benchmarks.build_scaling 50 200",
    )
    parser.add_argument(
        "N", nargs="*", type=_interval_count, help=f"numbers of intervals (default {NS})"
    )
    Ns = parser.parse_args(argv).N or list(NS)
    print(f"{'method':>20} {'N':>5} {'build [s]':>10} {'peak [MB]':>10} {'expand [s]':>11}")
    for method, options in CASES:
        for N in Ns:
            r = measure(method, N, False, options)
            e = measure(method, N, True, options) if N <= EXPAND_MAX_N else None
            col = f"{e['seconds']:11.2f}" if e else f"{'-':>11}"
            print(f"{method:>20} {N:>5} {r['seconds']:10.2f} {r['peak_rss_mb']:10.0f} {col}")


if __name__ == "__main__":
    main()
