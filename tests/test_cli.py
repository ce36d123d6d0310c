"""The command line: nmpc solve with direct and exact methods, and its errors."""

import pytest

from nmpc.cli import main


def test_solve_with_a_transcription_and_plot(tmp_path, capsys):
    out = tmp_path / "cp.png"
    assert (
        main(
            [
                "solve",
                "cartpole_swingup",
                "--method",
                "collocation:degree=3,controls=interval",
                "-N",
                "50",
                "--plot",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "Solve_Succeeded" in text and "53.6628" in text
    assert out.stat().st_size > 10_000


def test_solve_with_pontryagin_and_hjb(capsys):
    assert main(["solve", "min_time_double_integrator", "--method", "pontryagin"]) == 0
    text = capsys.readouterr().out
    assert "switches    [1.]" in text and "final time  2 s" in text
    assert (
        main(
            [
                "solve",
                "min_time_double_integrator",
                "--method",
                "hjb:nodes=121,controls=3,dt=0.05,box=[(-1.5,1.5),(-1.5,1.5)]",
            ]
        )
        == 0
    )
    v = float(capsys.readouterr().out.split("V(x0)")[1].split()[0])
    # the grid's O(dx + dt) error with dt fixed at 0.05 (not following the grid, as the
    # defaults do): measured 0.091 with the grid-node target; the defaults give 0.003
    assert v == pytest.approx(2.0, abs=0.15)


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


# -- one namespace, one set of conventions (issue 9) --------------------------------------------
def test_the_console_script_and_python_m_nmpc_agree_on_the_version():
    import subprocess
    import sys
    from pathlib import Path

    import nmpc

    script = Path(sys.executable).with_name("nmpc")
    a = subprocess.run([str(script), "--version"], capture_output=True, text=True, check=True)
    b = subprocess.run(
        [sys.executable, "-m", "nmpc", "--version"], capture_output=True, text=True, check=True
    )
    assert a.stdout == b.stdout == f"nmpc {nmpc.__version__}\n"


def test_list_shows_every_problem_scenario_and_method_of_the_registries(capsys):
    from nmpc.benchmarks.problems import scenario_names
    from nmpc.commands import EXACT_METHODS
    from nmpc.ocp.library import PROBLEMS
    from nmpc.sims.scenarios import SCENARIOS
    from nmpc.transcription import METHODS

    assert main(["list"]) == 0
    names = {
        line.split()[0]
        for line in capsys.readouterr().out.splitlines()
        if line.startswith("  ") and line.strip()
    }
    expected = set(PROBLEMS) | set(METHODS) | set(EXACT_METHODS) | set(scenario_names())
    assert expected <= names
    assert set(SCENARIOS) <= names  # "drone figure8", "car circle", ...
    assert "bryson_denham" in PROBLEMS  # the benchmark's problems are the library's


@pytest.mark.parametrize("command", ["solve", "list", "sim", "bench"])
def test_every_help_states_the_purpose_and_an_example(command, capsys):
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "examples:" in text and f"nmpc {command}" in text.split("examples:")[1]
    assert "``" not in text


def test_the_top_level_help_has_no_markup(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "solve" in text and "sim" in text and "bench" in text
    assert "`" not in text


def _parse(argv):
    from nmpc.cli import build_parser

    return vars(build_parser().parse_args(argv))


@pytest.mark.parametrize(
    "old, new",
    [
        (["sim", "drone", "--horizon", "12"], ["sim", "drone", "-N", "12"]),
        (["sim", "drone", "--trace", "t.npz"], ["sim", "drone", "--out", "t.npz"]),
        (["sim", "drone", "--no-progress"], ["sim", "drone", "-q"]),
        (["sim", "drone", "--no-estimate"], ["sim", "drone", "--estimator", "none"]),
        (["bench", "--N", "10,20"], ["bench", "-N", "10,20"]),
        (["bench", "--methods", "a;b"], ["bench", "--method", "a;b"]),
        (["bench", "--loop-methods", "a"], ["bench", "--loop-method", "a"]),
        (["bench", "--loop-N", "7"], ["bench", "--loop-intervals", "7"]),
    ],
)
def test_old_spellings_warn_and_mean_the_new_flag(old, new):
    with pytest.warns(
        FutureWarning, match=f"{old[-2] if old[-1][0] != '-' else old[-1]} is deprecated"
    ):
        got = _parse(old)
    assert got == _parse(new)


def test_sim_noise_is_per_measured_quantity_and_a_bare_std_is_deprecated():
    got = _parse(["sim", "car", "--noise", "position=0.01", "--noise", "heading=0.02"])
    assert got["noise"] == [("position", 0.01), ("heading", 0.02)]
    with pytest.warns(FutureWarning, match="--noise STD .* is deprecated"):
        assert _parse(["sim", "car", "--noise", "0.01"])["noise"] == [(None, 0.01)]
    got = _parse(["sim", "drone", "--measure", "position,attitude", "--estimator", "mhe"])
    assert got["measure"] == ["position,attitude"] and got["estimator"] == "mhe"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--estimator", "ukf"], "--estimator must be none or one of ['ekf', 'mhe']"),
        (["--estimator", "none", "--measure", "position"], "--measure needs an estimator"),
        (["--noise", "position=0.1", "--noise", "0.2"], "give NAME=STD per measured quantity"),
        (["--noise", "lidar=0.1"], "unknown measurement 'lidar'"),
        (["--measure", "lidar"], "unknown measurement 'lidar'"),
    ],
)
def test_sim_rejects_bad_estimation_flags(argv, message, capsys):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        assert main(["sim", "car", "--duration", "0.1", "-q", *argv]) == 2
    assert message in capsys.readouterr().err


def test_sim_rejects_a_negative_noise_std(capsys):
    with pytest.raises(SystemExit):
        _parse(["sim", "car", "--noise", "position=-1"])
    assert "a noise std must be >= 0" in capsys.readouterr().err


def test_unified_flags_drive_solve(tmp_path, capsys):
    import json

    out, fig = tmp_path / "sol.json", tmp_path / "sol.png"
    assert (
        main(
            [
                "solve",
                "bryson_denham",
                "--method",
                "collocation:degree=3",
                "--intervals",
                "20",
                "--solver-option",
                "tol=1e-10",
                "--plot",
                str(fig),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    data = json.loads(out.read_text())
    assert data["success"] and len(data["t"]) == 21
    # J* = 4 / (9 l) = 4 for l = 1/9; N = 20 is O(h^2) above it: measured 5.1e-3
    assert data["objective"] == pytest.approx(4.0, rel=1e-2)
    assert fig.stat().st_size > 10_000
    assert "Solve_Succeeded" in capsys.readouterr().out


def test_flags_that_do_not_apply_to_an_exact_method_are_named(capsys):
    for flag in (["-N", "20"], ["--solver-option", "max_iter=3"], ["--out", "x.npz"]):
        assert main(["solve", "min_time_double_integrator", "--method", "hjb", *flag]) == 2
        err = capsys.readouterr().err
        assert flag[0].lstrip("-") in err and "does not apply to --method hjb" in err


def test_exact_methods_plot_their_own_pictures(tmp_path):
    pmp, hjb = tmp_path / "pmp.png", tmp_path / "hjb.png"
    assert (
        main(["solve", "min_time_double_integrator", "--method", "pontryagin", "--plot", str(pmp)])
        == 0
    )
    assert (
        main(
            [
                "solve",
                "min_time_double_integrator",
                "--method",
                "hjb:nodes=61,controls=3,dt=0.05,box=[(-1.5,1.5),(-1.5,1.5)]",
                "--plot",
                str(hjb),
            ]
        )
        == 0
    )
    assert pmp.stat().st_size > 10_000 and hjb.stat().st_size > 10_000
