"""The benchmark suite of ``nmpc bench``: problems x methods x N open loop, scenarios x methods
closed loop, the plain-CasADi baseline of benchmarks/PROBLEMS.md, the executors (local, Ray,
Dask), the results document and its report."""

#: the modules of nmpc.benchmarks, imported by name
__all__ = [
    "baseline",
    "bench_cli",
    "cells",
    "hjb_scaling",
    "mpc_timing",
    "problems",
    "report",
    "schema",
    "suite",
]
