"""The command line: nmpc solve with direct and exact methods, and its errors."""

import pytest

from benchmarks.cli import main


def test_solve_with_a_transcription_and_plot(tmp_path, capsys):
    out = tmp_path / "cp.png"
    assert main(["solve", "cartpole_swingup", "--method", "collocation:degree=3",
                 "-N", "50", "--plot", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Solve_Succeeded" in text and "53.6628" in text
    assert out.stat().st_size > 10_000


def test_solve_with_pontryagin_and_hjb(capsys):
    assert main(["solve", "min_time_double_integrator", "--method", "pontryagin"]) == 0
    text = capsys.readouterr().out
    assert "switches    [1.]" in text and "final time  2 s" in text
    assert main(["solve", "min_time_double_integrator", "--method",
                 "hjb:nodes=121,controls=3,dt=0.05,box=[(-1.5,1.5),(-1.5,1.5)]"]) == 0
    v = float(capsys.readouterr().out.split("V(x0)")[1].split()[0])
    assert v == pytest.approx(2.0, abs=0.1)


def test_exact_methods_say_where_they_do_not_apply(capsys):
    assert main(["solve", "quadrotor_point_to_point", "--method", "hjb"]) == 2
    assert "1 to 3 states" in capsys.readouterr().err
    assert main(["solve", "linear_quadratic", "--method", "hjb"]) == 2
    assert "bounded controls" in capsys.readouterr().err


def test_cli_errors_are_one_line(capsys):
    assert main(["solve", "nope"]) == 2
    assert "unknown problem 'nope'" in capsys.readouterr().err
    assert main(["solve", "cartpole_swingup", "--method", "collocation:degree=20"]) == 2
    assert "degree must be an integer from 1 to 9" in capsys.readouterr().err
