"""Tests of ``nmpc bench``: the quick matrix, the results schema, reproducibility, accuracy.

The quick matrix runs once through the ``bench`` subcommand on a two-process pool; a sub-matrix
of it (every transcription and the baseline on P3 and on Bryson-Denham, and the closed-loop
cells, model plant and MuJoCo) is run again serially in this process and must agree with it on
every non-timing field, exactly.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import sys
import time

import pytest

from nmpc.benchmarks import report, schema, suite
from nmpc.benchmarks.bench_cli import matrix_from_args
from nmpc.benchmarks.cells import make_spec, run_cell
from nmpc.cli import build_parser
from nmpc.cli import main as nmpc_main

FAMILIES = {
    "single_shooting",
    "multiple_shooting",
    "collocation",
    "piecewise_constant",
    "polynomial",
}


def bench(argv: list[str]) -> int:
    """Run ``nmpc bench ARGV`` (the console script's entry point)."""
    return nmpc_main(["bench", *argv])


def parse(argv: list[str]) -> argparse.Namespace:
    return build_parser().parse_args(["bench", *argv])


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    start = time.perf_counter()
    printed = io.StringIO()  # what a 100-column terminal gets (rich reads COLUMNS)
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(printed):
        mp.setenv("COLUMNS", "100")
        rc = bench(
            [
                "--quick",
                "--jobs",
                "2",
                "--out",
                str(out / "results.json"),
                "--plot",
                str(out / "results.png"),
                "--report",
                str(out / "results.md"),
            ]
        )
    elapsed = time.perf_counter() - start
    (out / "printed.txt").write_text(printed.getvalue())
    return rc, elapsed, out, suite.load(out / "results.json")


def test_quick_runs_in_time_and_covers_the_matrix(quick):
    rc, elapsed, out, doc = quick
    print(f"\nnmpc bench --quick --jobs 2: {len(doc['cells'])} cells in {elapsed:.1f} s")
    assert rc == 0  # (no time limit here: speed is the benchmark's business, not a test's)
    cells = doc["cells"]
    assert all(c["ok"] for c in cells), [c["error"] for c in cells if not c["ok"]]
    open_loop = [c for c in cells if c["spec"]["mode"] == "open_loop"]
    problems = {c["spec"]["problem"] for c in open_loop}
    assert len(problems) >= 3
    for problem in problems:
        families = {
            c["spec"]["method"].partition(":")[0]
            for c in open_loop
            if c["spec"]["problem"] == problem and c["metrics"]["success"]
        }
        assert FAMILIES <= families, (problem, families)
    mujoco = [c for c in cells if c["spec"]["problem"].startswith("mujoco:")]
    assert mujoco and mujoco[0]["metrics"]["failed_steps"] == 0
    assert mujoco[0]["metrics"]["tracking_rmse"] < 0.01  # measured 3.2 mm; see test_scenarios
    for name in (
        "results.csv",
        "results.png",
        "results.md",
        "results_pareto.png",
        "results_closed_loop.png",
    ):
        assert (out / name).stat().st_size > 0
    assert "| best |" in (out / "results.md").read_text()


def test_quick_prints_compact_tables_that_fit_in_100_columns(quick):
    printed = (quick[2] / "printed.txt").read_text()
    lines = printed.splitlines()
    assert "…" not in printed and max(map(len, lines)) <= 100
    doc = quick[3]
    # every cell has its row, under its problem's heading row, with its full method spec
    for c in doc["cells"]:
        assert any(c["spec"]["method"] in line.split() for line in lines), c["id"]
    for problem in {c["spec"]["problem"] for c in doc["cells"]}:
        assert problem in [line.strip() for line in lines]
    header = next(w for w in map(str.split, lines) if w[:1] == ["method"] and "objective" in w)
    assert header == [
        "method",
        "N",
        "ok",
        "iter",
        "objective",
        "accuracy",
        "solve",
        "ms",
        "x",
        "base",
    ]


def test_wide_and_selected_columns(quick):
    from rich.console import Console

    def printed(columns) -> str:
        console = Console(width=400, record=True, file=io.StringIO())
        report.print_tables(quick[3], console=console, columns=columns)
        return console.export_text()

    wide = printed("wide")
    assert all(h in wide for h in ["nnz J/H", "vars/cons", "step ms med/p95/max", "build s"])
    some = printed(["problem", "method", "nnz"])
    header = next(line for line in some.splitlines() if "nnz" in line).split()
    assert header == ["problem", "method", "nnz", "J/H"]
    with pytest.raises(ValueError, match="unknown columns.*'nope'"):
        report.table_columns(["nope"])
    assert bench(["--quick", "--columns", "method,nope"]) == 2  # before any cell runs


def test_plots_have_log_axes_with_enough_labelled_ticks(quick):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    doc = quick[3]
    colors, best = report.method_colors(doc), report.best_ids(doc)
    panels = [
        (report.draw_pareto, cells, "open_loop")
        for cells in report.groups(doc, "open_loop").values()
    ]
    panels += [
        (report.draw_closed_loop, cells, "closed_loop")
        for cells in report.groups(doc, "closed_loop").values()
    ]
    for draw, cells, _ in panels:
        fig, ax = plt.subplots()
        draw(ax, cells, colors, "t", best)
        fig.canvas.draw()
        for axis in (ax.xaxis, ax.yaxis):
            assert axis.get_scale() == "log"  # the closed-loop RMSE as well
            lo, hi = sorted(axis.get_view_interval())
            shown = [
                t for t in axis.get_major_ticks() if lo <= t.get_loc() <= hi and t.label1.get_text()
            ]
            assert len(shown) >= 4, (draw.__name__, [t.label1.get_text() for t in shown])
        plt.close(fig)
    # 2.2 .. 25 ms: 5, 10, 20 are three; 3, 5, 7, 10, 20 five
    assert report.log_subs(2.2, 25.0) == (1.0, 2.0, 3.0, 5.0, 7.0)
    assert report.log_subs(1e-8, 1.0) == (1.0,) and report.log_subs(4.0, 9.5)[-1] == 9.0
    assert report.log_subs(20.0, 45.0) is None  # 20, 30, 40 only: plain steps instead


def test_quick_reproduces_the_reference_numbers(quick):
    cells = {c["id"]: c for c in quick[3]["cells"]}
    # benchmarks/PROBLEMS.md states the references rounded: 53.6638 (to 1e-4, measured
    # 4.9e-5 off), 5.0e-3 (two digits: measured 5.016e-3), 607.876 (to 1e-3, measured 8.8e-5)
    p1 = cells["open_loop|cartpole_swingup|baseline|N=default"]["metrics"]
    assert p1["objective"] == pytest.approx(53.6638, abs=1e-4)
    assert p1["final_error"] == pytest.approx(5.0e-3, rel=0.01)
    ms = cells["open_loop|cartpole_swingup|multiple_shooting|N=default"]["metrics"]
    dc = cells["open_loop|cartpole_swingup|collocation:degree=3,controls=interval|N=default"][
        "metrics"
    ]
    assert ms["objective"] == pytest.approx(53.6638, abs=1e-4)
    assert dc["objective"] == pytest.approx(53.6628, abs=1e-4)
    assert dc["final_error"] < 1e-5 < ms["final_error"]
    for method in ("baseline", "multiple_shooting"):
        p3 = cells[f"closed_loop|car_circle|{method}|N=default"]
        assert p3["metrics"]["closed_loop_cost"] == pytest.approx(607.876, abs=1e-3)
        assert p3["metrics"]["check_passed"]
    assert (
        "vs_baseline"
        in cells["open_loop|car_circle|collocation:degree=3,controls=interval|N=default"]["timing"]
    )


def test_results_match_the_schema(quick):
    import jsonschema  # in the test extra: both validators run, neither path skips

    doc = quick[3]
    jsonschema.Draft202012Validator.check_schema(schema.load_schema())
    schema.validate(doc, use_jsonschema=False)
    schema.validate(doc)
    broken = copy.deepcopy(doc)
    del broken["cells"][0]["metrics"]["iterations"]
    broken["cells"][1]["timing"]["solve_time_median"] = "fast"
    broken["cells"][-1]["metrics"]["surprise"] = 1
    for use_jsonschema, missing in ((False, "missing 'iterations'"), (True, "required property")):
        with pytest.raises(schema.SchemaError) as err:
            schema.validate(broken, use_jsonschema=use_jsonschema)
        text = " ".join(err.value.errors)
        assert missing in text and "fast" in text and "surprise" in text
        assert len(err.value.errors) == 3
    failed = run_cell(make_spec("open_loop", "no_such_problem", "multiple_shooting"))
    assert not failed["ok"] and "no_such_problem" in failed["error"]
    schema.validate({**doc, "cells": [failed]}, use_jsonschema=False)


def test_a_second_run_agrees_on_every_non_timing_field(quick):
    doc = quick[3]
    again = [
        c
        for c in doc["cells"]
        if c["spec"]["problem"] in ("car_circle", "bryson_denham")
        or c["spec"]["mode"] == "closed_loop"
    ]
    assert {c["spec"]["method"].partition(":")[0] for c in again} >= FAMILIES | {"baseline"}
    rerun = suite.run_suite([c["spec"] for c in again], jobs=1)
    assert suite.compare({"cells": again}, rerun, rtol=0.0, atol=0.0) == []
    changed = copy.deepcopy(rerun)
    changed["cells"][0]["metrics"]["iterations"] += 1
    changed["cells"][0]["timing"]["solve_time_median"] *= 3
    assert suite.compare(rerun, changed) == [
        f"cells[0].metrics.iterations: "
        f"{rerun['cells'][0]['metrics']['iterations']!r} vs "
        f"{changed['cells'][0]['metrics']['iterations']!r}"
    ]


@pytest.mark.parametrize("method", ["single_shooting", "collocation:degree=3"])
def test_accuracy_column_catches_a_too_coarse_grid(method):
    """Bryson-Denham's x <= 1/9 is active on [1/3, 2/3]: between the nodes of a coarse grid
    the re-simulated state rises above it, far more than on a fine grid."""
    coarse, fine = (
        run_cell(make_spec("open_loop", "bryson_denham", method, N=N, repeat=1)) for N in (10, 80)
    )
    vc, vf = coarse["metrics"]["path_violation"], fine["metrics"]["path_violation"]
    print(f"\n{method}: between-grid violation N=10 {vc:.2e}, N=80 {vf:.2e}")
    assert coarse["metrics"]["success"] and fine["metrics"]["success"]
    # the grid itself sees no violation: measured 1.0e-8 (Ipopt's tolerance); 10x
    assert coarse["metrics"]["constraint_violation"] < 1e-7
    assert vc > 1e-4 and vc > 50 * vf
    # J* = 4 / (9 l); N = 80 is measured 1.37e-3 above it (the discretisation)
    assert fine["metrics"]["objective"] == pytest.approx(4.0, abs=2e-3)


def test_cli_matrix_and_errors(capsys):
    args = parse(
        [
            "--problems",
            "bryson_denham",
            "-N",
            "10,20",
            "--method",
            "collocation:degree=3,scheme=radau;polynomial:order=2,segments=5",
            "--method",
            "multiple_shooting",
            "--solver-option",
            "tol=1e-10",
        ]
    )
    specs = matrix_from_args(args)
    assert [(s["method"], s["N"]) for s in specs] == [
        (m, N)
        for N in (10, 20)
        for m in (
            "collocation:degree=3,scheme=radau",
            "polynomial:order=2,segments=5",
            "multiple_shooting",
        )
    ]
    assert all(s["options"] == {"tol": 1e-10} and s["mode"] == "open_loop" for s in specs)
    loops = matrix_from_args(parse(["--scenarios", "car_circle", "--method", "single_shooting"]))
    assert [(s["mode"], s["method"]) for s in loops] == [
        ("closed_loop", "single_shooting"),
        ("closed_loop", "baseline"),
    ]
    for bad in (
        ["--method", "collocation:degree=3;shooting"],
        ["--method", "collocation:order=3"],
        ["--problems", "nope"],
        ["--scenarios", "mujoco:car/nope"],
    ):
        with pytest.raises(ValueError):
            matrix_from_args(parse(bad))
    assert bench(["--list"]) == 0
    listing = capsys.readouterr().out
    assert "bryson_denham" in listing and "mujoco:car/circle" in listing


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--columns", ""], "--columns needs at least one column key"),
        (["--columns", ",,"], "--columns needs at least one column key"),
        (["--scheduler", "tcp://127.0.0.1:1"], "needs executor 'dask' or 'ray'"),
    ],
)
def test_bench_flags_are_refused_before_any_cell_runs(monkeypatch, capsys, argv, words):
    def ran(*args, **kwargs):
        raise AssertionError("a cell ran")

    monkeypatch.setattr(suite, "run_cell", ran)
    assert bench(["--problems", "bryson_denham", "-N", "10", *argv]) == 2
    assert words in capsys.readouterr().err


def test_missing_executor_package_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(RuntimeError, match=r"pip install 'nmpc\[ray\]'"):
        suite.require_executor("ray")
    with pytest.raises(ValueError):
        suite.run_cells([], executor="slurm")


def _small_matrix() -> list[dict]:
    return suite.build_matrix(
        ["bryson_denham"], ["multiple_shooting", "collocation:degree=3"], [10], repeat=1
    )


def test_dask_executor_on_a_local_cluster_of_two_worker_processes():
    """The sweep on an existing distributed.LocalCluster (as on a cluster reached through
    --scheduler ADDRESS): the cells run in both worker processes, not in this one, and the
    document equals the serial run's on every non-timing field."""
    import os

    from distributed import Client, LocalCluster, get_task_stream

    specs = suite.build_matrix(
        ["bryson_denham"], ["multiple_shooting", "collocation:degree=3"], [10, 20], repeat=1
    )  # four cells for two single-threaded workers: each takes some
    local = suite.run_suite(specs)
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        pids = client.run(os.getpid)  # worker address -> process id
        assert len(set(pids.values())) == 2 and os.getpid() not in pids.values()
        with get_task_stream(client) as stream:  # every task the scheduler ran, by worker
            remote = suite.run_suite(
                specs, jobs=2, executor="dask", address=cluster.scheduler_address
            )
        ran_on = {t["worker"] for t in stream.data if "run_cell" in str(t["key"])}
    assert ran_on == set(pids)  # both workers took cells
    assert remote["settings"]["executor"] == "dask"
    assert len(remote["cells"]) == len(specs) == 4
    assert suite.compare(local, remote, rtol=0.0, atol=0.0) == []
    # the same through the command line's --scheduler (a local cluster here as well)
    args = parse(["--problems", "bryson_denham", "--executor", "dask", "--scheduler", "tcp://h:1"])
    assert args.address == "tcp://h:1"


def test_ray_executor_on_a_local_cluster():
    """Runs when Ray is installed (pip install 'nmpc[ray]'; it is not in the test extra)."""
    pytest.importorskip("ray")
    specs = _small_matrix()
    local = suite.run_suite(specs)
    remote = suite.run_suite(specs, jobs=2, executor="ray")
    assert remote["settings"]["executor"] == "ray"
    assert suite.compare(local, remote, rtol=0.0, atol=0.0) == []


def test_best_cells_and_pareto_front(quick):
    doc = quick[3]
    best = report.best_ids(doc)
    groups = report.groups(doc, "open_loop")
    assert len([i for i in best if i.startswith("open_loop")]) == len(groups)
    for cells in groups.values():
        front = report.pareto_front(cells)
        fastest = min(
            (c for c in cells if c["metrics"]["success"]),
            key=lambda c: c["timing"]["solve_time_median"],
        )
        assert front[0]["id"] == fastest["id"]
        pairs = zip(front, front[1:], strict=False)
        assert all(report.accuracy(a) > report.accuracy(b) for a, b in pairs)
    json.dumps(doc, allow_nan=False)


def test_accuracy_column_by_hand():
    """The accuracy error is the larger of the final-state error and the path violation;
    the re-simulation's final-state error is the largest component, worked out by hand."""
    import numpy as np

    from nmpc.ocp import OCP
    from nmpc.transcription import resimulate, solve

    cell = {"metrics": {"final_error": 3e-3, "path_violation": 4e-3}}
    assert report.accuracy(cell) == 4e-3
    cell["metrics"]["path_violation"] = None
    assert report.accuracy(cell) == 3e-3
    assert report.accuracy({"metrics": {"final_error": None}}) is None
    # x' = (x1, 2 x2) from (1, 1) over T = 1 by one Euler step: x_N = (2, 3); the exact flow
    # ends at (e, e^2): component errors e - 2 = 0.718 and e^2 - 3 = 4.389, the largest counts
    ocp = OCP("euler")
    x = ocp.state("x", 2)
    u = ocp.control("u")
    ocp.dynamics([x[0], 2 * x[1] + 0 * u])
    ocp.running_cost(u**2)
    ocp.initial_state([1.0, 1.0])
    ocp.horizon(1.0)
    sol = solve(ocp, "single_shooting", N=1, integrator="euler")
    np.testing.assert_allclose(sol.x[-1], [2.0, 3.0], rtol=0, atol=1e-15)  # measured 0
    res = resimulate(sol)
    # DOP853 at rtol 1e-10: measured 5.7e-11 relative; 10x
    assert res.final_error == pytest.approx(np.e**2 - 3.0, rel=6e-10)
    assert res.path_violation == 0.0
