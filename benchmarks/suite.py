"""The benchmark suite: a matrix of cells, the executors that run it, the results document.

``build_matrix`` crosses problems x methods x N (open loop) and scenarios x methods (closed
loop), adding the plain-CasADi baseline where one exists. ``run_suite`` maps
``cells.run_cell`` over the matrix with an executor ('local': a loop, or a process pool for
``jobs > 1``; 'ray' or 'dask': the optional extras, on a local single-node cluster or on
``address``), and returns the results document of ``schema.json``: the cells in matrix order,
the framework/baseline time ratios, and the versions and CPU that reproduce the run.
``compare`` lists where two documents differ outside the timings.
"""

from __future__ import annotations

import csv
import datetime as dt
import glob
import importlib
import json
import logging
import multiprocessing
import os
import platform
import signal
import subprocess
from collections.abc import Callable, Iterable
from importlib import metadata
from pathlib import Path

import numpy as np

from nmpc.transcription.outputs import write_atomic, write_text_atomic

from .baseline import BASELINE_PROBLEMS
from .cells import BASELINE, FATROP_BASELINE, cell_id, make_spec, run_cell
from .problems import MODEL_SCENARIOS

SCHEMA_ID = "nmpc-bench/1"
EXECUTORS = ("local", "ray", "dask")
#: One spec per transcription backend (collocation with held controls: benchmarks/PROBLEMS.md
#: defines the problems with u piecewise constant).
TRANSCRIPTIONS = [
    "single_shooting",
    "multiple_shooting",
    "collocation:degree=3,controls=interval",
    "piecewise_constant:segments=10",
    "polynomial:order=3,segments=5",
]
OPEN_LOOP_PROBLEMS = ["cartpole_swingup", "quadrotor_hover", "car_circle", "bryson_denham"]

#: ``--quick``: every backend on four problems at their own N, P3 and the MuJoCo car in
#: closed loop, with baselines; about a minute on two cores.
QUICK = {
    "problems": OPEN_LOOP_PROBLEMS,
    "methods": TRANSCRIPTIONS,
    "Ns": [None],
    "repeat": 3,
    "scenarios": ["car_circle", "mujoco:car/circle"],
    "loop_methods": ["multiple_shooting"],
}
#: The default (full) matrix.
FULL = {
    "problems": OPEN_LOOP_PROBLEMS,
    "methods": TRANSCRIPTIONS[:3]
    + ["collocation:degree=2,scheme=radau,controls=interval"]
    + TRANSCRIPTIONS[3:],
    "Ns": [10, 20, 50],
    "repeat": 5,
    "scenarios": ["quadrotor_hover", "car_circle", "mujoco:car/circle", "mujoco:drone/hover"],
    "loop_methods": None,
}


def build_matrix(
    problems: Iterable[str],
    methods: list[str],
    Ns: Iterable[int | None] = (None,),
    scenarios: Iterable[str] = (),
    loop_methods: list[str] | None = None,
    loop_N: int | None = None,
    repeat: int = 5,
    options: dict | None = None,
    seed: int = 0,
    period: float | None = None,
    baseline: bool = True,
    solvers: Iterable[str] = ("ipopt",),
    compiled: bool = False,
) -> list[dict]:
    """The cell specs: problems x N x (methods x solvers + baseline), then scenarios x
    (loop_methods, default 'methods', x solvers + baseline; with a fatrop solver also the
    hand-written fatrop + JIT baseline). N None is the problem's own N."""
    common = {"repeat": repeat, "options": dict(options or {}), "seed": seed}
    solvers = list(solvers)
    specs = []

    def cells(mode: str, problem: str, methods: list[str], extra: list[str], **fields):
        for method in methods:
            for solver in solvers:
                specs.append(
                    make_spec(
                        mode, problem, method, solver=solver, compiled=compiled, **fields, **common
                    )
                )
        for method in extra:
            specs.append(make_spec(mode, problem, method, **fields, **common))

    fatrop = any(s.partition(":")[0] == "fatrop" for s in solvers)
    for problem in problems:
        for N in Ns:
            extra = [BASELINE] if baseline and problem in BASELINE_PROBLEMS else []
            cells("open_loop", problem, list(methods), extra, N=N)
    for scenario in scenarios:
        extra = [BASELINE] if baseline and scenario in MODEL_SCENARIOS else []
        extra += [FATROP_BASELINE] if extra and fatrop else []
        cells(
            "closed_loop", scenario, list(loop_methods or methods), extra, N=loop_N, period=period
        )
    ids = [cell_id(s) for s in specs]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise ValueError(f"the matrix lists cells twice: {dupes}")
    return specs


# -- executors -----------------------------------------------------------------------------
def run_cells(
    specs: list[dict],
    jobs: int = 1,
    executor: str = "local",
    address: str | None = None,
    on_result: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Results of ``run_cell`` for every spec, in matrix order; ``on_result`` is called as
    each cell finishes (in completion order)."""
    require_executor(executor)
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    if address is not None and executor == "local":
        raise ValueError(f"a scheduler address ({address!r}) needs executor 'dask' or 'ray'")
    done = on_result or (lambda result: None)
    if not specs:
        return []
    if executor == "ray":
        results = _run_ray(specs, jobs, address, done)
    elif executor == "dask":
        results = _run_dask(specs, jobs, address, done)
    elif jobs == 1:
        results = []
        for spec in specs:
            results.append(run_cell(spec))
            done(results[-1])
    else:
        results = _run_pool(specs, jobs, done)
    order = {cell_id(s): i for i, s in enumerate(specs)}
    return sorted(results, key=lambda r: order[r["id"]])


def _run_pool(specs: list[dict], jobs: int, done: Callable[[dict], None]) -> list[dict]:
    """A local process pool (spawned workers: no state inherited from the parent; they ignore
    SIGINT, and are terminated at once when the parent is interrupted)."""
    ctx = multiprocessing.get_context("spawn")
    results = []
    pool = ctx.Pool(jobs, initializer=_ignore_sigint)
    try:
        for result in pool.imap_unordered(run_cell, specs):
            results.append(result)
            done(result)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()
    return results


def _ignore_sigint() -> None:
    """A worker leaves Ctrl-C (sent to the whole process group) to the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def require_executor(executor: str) -> None:
    """Raise RuntimeError, saying what to install, unless the executor's package imports."""
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    module = {"ray": "ray", "dask": "dask.distributed"}.get(executor)
    if module is None:
        return
    try:
        importlib.import_module(module)
    except ImportError as err:
        raise RuntimeError(
            f"--executor {executor} needs the optional package {executor!r}: "
            f"pip install 'nmpc[{executor}]'"
        ) from err


def _run_ray(
    specs: list[dict], jobs: int, address: str | None, done: Callable[[dict], None]
) -> list[dict]:
    """Ray tasks, one CPU each: on ``address`` or on a local single-node cluster of ``jobs``
    CPUs started (and stopped) here."""
    require_executor("ray")
    import ray

    started = not ray.is_initialized()
    if started:
        kwargs = {"address": address} if address else {"num_cpus": jobs}
        ray.init(
            include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR, **kwargs
        )
    try:
        task = ray.remote(num_cpus=1)(run_cell)
        pending = [task.remote(s) for s in specs]
        results = []
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            results.append(ray.get(ready[0]))
            done(results[-1])
        return results
    finally:
        if started:
            ray.shutdown()


def _run_dask(
    specs: list[dict], jobs: int, address: str | None, done: Callable[[dict], None]
) -> list[dict]:
    """Dask futures on the scheduler at ``address`` or on a local cluster of ``jobs``
    single-threaded worker processes started (and stopped) here."""
    require_executor("dask")
    from dask.distributed import Client, LocalCluster
    from dask.distributed import as_completed as dask_completed

    cluster = None
    if address is None:
        cluster = LocalCluster(
            n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=None
        )
    client = Client(address or cluster)
    try:
        futures = client.map(run_cell, specs, pure=False)
        results = []
        for future in dask_completed(futures):
            results.append(future.result())
            done(results[-1])
        return results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# -- the document --------------------------------------------------------------------------
def run_suite(
    specs: list[dict],
    jobs: int = 1,
    executor: str = "local",
    address: str | None = None,
    command: str | None = None,
    on_result: Callable[[dict], None] | None = None,
    finished: dict[str, dict] | None = None,
) -> dict:
    """Run the matrix and return the results document; the cells in 'finished' (by id, from
    'finished_cells') are not run again but taken as they are."""
    finished = finished or {}
    start = dt.datetime.now(dt.timezone.utc)
    todo = [s for s in specs if cell_id(s) not in finished]
    cells = run_cells(todo, jobs, executor, address, on_result)
    return document(
        in_matrix_order(specs, [*finished.values(), *cells]), start, command, jobs, executor
    )


def document(
    cells: list[dict],
    start: dt.datetime,
    command: str | None = None,
    jobs: int = 1,
    executor: str = "local",
    interrupted: str | None = None,
    env: dict | None = None,
) -> dict:
    """The results document of 'cells' (in matrix order) of a run started at 'start' on the
    'environment()' 'env' (default: read now); a partial one names the signal that
    'interrupted' it."""
    cells = [dict(c, timing=dict(c["timing"])) for c in cells]
    for c in cells:
        for key in ("vs_baseline", "vs_fatrop_baseline"):
            c["timing"].pop(key, None)
    attach_baseline_ratios(cells)
    wall = (dt.datetime.now(dt.timezone.utc) - start).total_seconds()
    doc = {
        "schema": SCHEMA_ID,
        "created": start.isoformat(timespec="seconds"),
        "command": command,
        "settings": {"jobs": jobs, "executor": executor},
        "environment": environment() if env is None else env,
        "wall_time": wall,
        "cells": cells,
    }
    if interrupted is not None:
        doc["interrupted"] = interrupted
    return doc


def in_matrix_order(specs: list[dict], cells: list[dict]) -> list[dict]:
    """The cells of the matrix 'specs' in its order."""
    order = {cell_id(s): i for i, s in enumerate(specs)}
    return sorted((c for c in cells if c["id"] in order), key=lambda c: order[c["id"]])


# -- the journal: one finished cell per line ------------------------------------------------
def journal_path(out: str | Path) -> Path:
    """The JSON Lines journal that goes with the document at 'out': results.json ->
    results.jsonl."""
    return Path(out).with_suffix(".jsonl")


def read_journal(path: str | Path, what: str = "--resume") -> list[dict]:
    """The cells of a journal; a last line cut short (the writer was killed) is skipped, any
    other line that is not a cell is a ValueError naming 'what'."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} {str(path)!r}: no such file")
    lines = path.read_text().splitlines()
    cells = []
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            cell = json.loads(line)
        except json.JSONDecodeError:
            if n == len(lines):
                break
            raise ValueError(f"{what} {str(path)!r}: line {n} is not JSON") from None
        if not isinstance(cell, dict) or not {"id", "spec", "ok"} <= set(cell):
            raise ValueError(f"{what} {str(path)!r}: line {n} is not a benchmark cell")
        cells.append(cell)
    return cells


def finished_cells(specs: list[dict], cells: list[dict]) -> dict[str, dict]:
    """The cells that are results of a spec of the matrix (same id and the same spec), by id
    (the last one of an id wins)."""
    wanted = {cell_id(s): s for s in specs}
    return {c["id"]: c for c in cells if wanted.get(c["id"]) == c["spec"]}


class Journal:
    """A JSON Lines file that gets each finished cell as one line, at once (one write of the
    whole line, on a file opened for appending): killed at any point, it holds every cell that
    finished. It starts with the 'cells' given (those resumed), replacing what was there."""

    def __init__(self, path: str | Path, cells: Iterable[dict] = ()) -> None:
        self.path = Path(path)
        write_text_atomic(self.path, "".join(_line(c) for c in cells))
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)

    def append(self, cell: dict) -> None:
        os.write(self._fd, _line(cell).encode())

    def close(self) -> None:
        os.close(self._fd)


def _line(cell: dict) -> str:
    return json.dumps(cell, allow_nan=False, separators=(",", ":")) + "\n"


def attach_baseline_ratios(cells: list[dict]) -> None:
    """timing['vs_baseline']: the cell's median solve time (open loop) or median step time
    (closed loop) over the baseline's on the same problem, N and options;
    timing['vs_fatrop_baseline'] the same over the hand-written fatrop + JIT baseline's."""

    def key(c: dict) -> tuple:
        s = c["spec"]
        return (
            s["mode"],
            s["problem"],
            c["metrics"].get("N"),
            json.dumps(s["options"], sort_keys=True),
        )

    field = {"open_loop": "solve_time_median", "closed_loop": "step_time_median"}
    base = {key(c): c for c in cells if c["ok"] and c["spec"]["method"] == BASELINE}
    fatrop = {key(c): c for c in cells if c["ok"] and c["spec"]["method"] == FATROP_BASELINE}
    for c in cells:
        f = field[c["spec"]["mode"]]
        for name, table in (("vs_baseline", base), ("vs_fatrop_baseline", fatrop)):
            b = table.get(key(c)) if c["ok"] else None
            if b is not None:
                c["timing"][name] = c["timing"][f] / b["timing"][f]


def ipopt_version() -> str | None:
    """The Ipopt shipped with CasADi, from its shared library's name (libipopt.so.3.14.19)."""
    import casadi

    root = os.path.dirname(casadi.__file__)
    for pattern in ("libipopt.so.*.*.*", "libipopt.*.*.*.dylib", "libipopt*.dll"):
        names = sorted(glob.glob(os.path.join(root, pattern)))
        if names:
            stem = os.path.basename(names[-1])
            digits = [p for p in stem.replace("-", ".").split(".") if p.isdigit()]
            return ".".join(digits[-3:]) if len(digits) >= 3 else stem
    return None


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).resolve().parent,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def environment() -> dict:
    """What reproduces the run: versions, the CPU, the Python, the commit."""
    import casadi
    import scipy

    try:
        import mujoco

        mj = mujoco.__version__
    except ImportError:
        mj = None
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu(),
        "cpu_count": os.cpu_count(),
        "casadi": casadi.__version__,
        "ipopt": ipopt_version(),
        "mujoco": mj,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "nmpc": _version("nmpc"),
        "git_commit": _git_commit(),
    }


def save(doc: dict, path: str | Path) -> list[Path]:
    """Write the document as JSON at 'path' and as CSV (one row per cell) next to it, each
    whole or not at all (a temporary file renamed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    rows = [flat_row(c) for c in doc["cells"]]
    columns = list(dict.fromkeys(k for r in rows for k in r))
    csv_path = path.with_suffix(".csv")

    def write(tmp: Path) -> None:
        with tmp.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, columns)
            writer.writeheader()
            writer.writerows(rows)

    write_atomic(csv_path, write)
    return [path, csv_path]


def load(path: str | Path) -> dict:
    return json.loads(Path(path).read_text())


def flat_row(cell: dict) -> dict:
    """One CSV row: id, spec, ok, error, then every scalar metric and timing."""
    row = {
        "id": cell["id"],
        **{k: v for k, v in cell["spec"].items() if k != "options"},
        "options": json.dumps(cell["spec"]["options"], sort_keys=True),
        "ok": cell["ok"],
        "error": cell["error"],
    }
    for group in ("metrics", "timing"):
        for k, v in cell[group].items():
            if not isinstance(v, (list, dict)):
                row[f"{group}.{k}"] = v
    return row


def deterministic(doc: dict) -> list[dict]:
    """The part of a document that must not change between runs: every cell without its
    timings."""
    return [{k: c[k] for k in ("id", "spec", "ok", "error", "metrics")} for c in doc["cells"]]


def compare(a: dict, b: dict, rtol: float = 1e-9, atol: float = 1e-12) -> list[str]:
    """Where two documents differ outside the timings (floats within rtol/atol agree)."""
    diffs: list[str] = []
    _diff(deterministic(a), deterministic(b), "cells", rtol, atol, diffs)
    return diffs


def _diff(x, y, where: str, rtol: float, atol: float, out: list[str]) -> None:
    if isinstance(x, dict) and isinstance(y, dict):
        for k in sorted(set(x) | set(y)):
            if k not in x or k not in y:
                out.append(f"{where}.{k}: only in {'first' if k in x else 'second'}")
            else:
                _diff(x[k], y[k], f"{where}.{k}", rtol, atol, out)
    elif isinstance(x, list) and isinstance(y, list):
        if len(x) != len(y):
            out.append(f"{where}: {len(x)} vs {len(y)} entries")
        for i, (p, q) in enumerate(zip(x, y, strict=False)):
            _diff(p, q, f"{where}[{i}]", rtol, atol, out)
    elif (
        (isinstance(x, float) or isinstance(y, float))
        and not isinstance(x, bool)
        and isinstance(x, (int, float))
        and isinstance(y, (int, float))
    ):
        if not abs(x - y) <= atol + rtol * abs(y):
            out.append(f"{where}: {x!r} vs {y!r}")
    elif x != y:
        out.append(f"{where}: {x!r} vs {y!r}")
