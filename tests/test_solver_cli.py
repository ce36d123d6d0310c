"""--solver and --compiled on the command line (issue 10): nmpc solve, nmpc bench's solver axis."""

import argparse

import pytest

from nmpc.benchmarks.bench_cli import command_line, matrix_from_args
from nmpc.benchmarks.cells import FATROP_BASELINE, cell_id, make_spec, run_cell
from nmpc.cli import build_parser, main


def parse(argv: list[str]) -> argparse.Namespace:
    return build_parser().parse_args(["bench", *argv])


def test_solve_with_another_solver(capsys):
    assert main(["solve", "bryson_denham", "-N", "20", "--solver", "fatrop:tol=1e-9"]) == 0
    text = capsys.readouterr().out
    assert "Fatrop(tol=1e-09)" in text and "(success, success)" in text


@pytest.mark.parametrize(
    "argv,words",
    [
        (["--solver", "snopt"], ["unknown solver 'snopt'"]),
        (["--solver", "fatrop", "--solver-option", "max_itr=3"], ["'max_itr'", "'max_iter'"]),
        (["--method", "single_shooting", "--solver", "fatrop"], ["fatrop needs a stage-wise NLP"]),
    ],
)
def test_solver_errors_are_one_named_line(argv, words, capsys):
    assert main(["solve", "cartpole_swingup", "-N", "10", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("nmpc: error:") and all(w in err for w in words), err


def test_exact_methods_refuse_a_solver(capsys):
    for flag in (["--solver", "fatrop"], ["--compiled"]):
        assert main(["solve", "min_time_double_integrator", "--method", "hjb", *flag]) == 2
        assert "does not apply to --method hjb" in capsys.readouterr().err


def test_bench_crosses_methods_with_solvers_and_adds_the_fatrop_baseline():
    args = parse(
        [
            "--problems",
            "bryson_denham",
            "-N",
            "10",
            "--method",
            "multiple_shooting;collocation",
            "--solver",
            "ipopt;fatrop",
            "--scenarios",
            "car_circle",
            "--compiled",
        ]
    )
    specs = matrix_from_args(args)
    opened = [(s["method"], s["solver"]) for s in specs if s["mode"] == "open_loop"]
    assert opened == [
        ("multiple_shooting", "ipopt"),
        ("multiple_shooting", "fatrop"),
        ("collocation", "ipopt"),
        ("collocation", "fatrop"),
    ]
    loops = [s["method"] for s in specs if s["mode"] == "closed_loop"]
    assert loops[-2:] == ["baseline", FATROP_BASELINE] and len(loops) == 6
    assert all(s["compiled"] for s in specs if s["method"] in ("multiple_shooting",))
    assert len({cell_id(s) for s in specs}) == len(specs)
    line = command_line(args)
    assert "--solver 'ipopt;fatrop'" in line and "--compiled" in line
    with pytest.raises(ValueError, match="'max_itr'"):
        matrix_from_args(parse(["--problems", "bryson_denham", "--solver", "fatrop:max_itr=2"]))
    with pytest.raises(ValueError, match="solver=ipopt|fatrop"):
        matrix_from_args(parse(["--scenarios", "car_circle", "--method", "baseline:solver=sqp"]))


def test_a_cell_runs_with_its_solver_and_ids_stay_those_of_ipopt():
    spec = make_spec("open_loop", "bryson_denham", "multiple_shooting", N=10, repeat=1)
    assert cell_id(spec) == "open_loop|bryson_denham|multiple_shooting|N=10"
    r = run_cell({**spec, "solver": "fatrop"})
    ref = run_cell(spec)
    assert r["ok"] and ref["ok"] and r["id"].endswith("|solver=fatrop")
    assert r["metrics"]["objective"] == pytest.approx(ref["metrics"]["objective"], rel=1e-10)
    assert r["metrics"]["method_repr"] == ref["metrics"]["method_repr"]
