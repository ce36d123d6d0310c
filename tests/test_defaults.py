"""Defaults that work (issue 13): every transcription solves P1 from the command line at its
defaults, segments follow N, and the HJB defaults are accurate (item 6).

References: benchmarks/PROBLEMS.md's P1 optimum 53.6638 for held controls with RK4 (plain
CasADi), T* = 2 of the minimum-time double integrator, and the scalar Riccati equation
integrated by scipy."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nmpc.cli import main
from nmpc.ocp import OCP
from nmpc.ocp.hjb import solve_ocp
from nmpc.ocp.library import get_problem
from nmpc.transcription import METHODS, solve
from nmpc.transcription.parametric import PiecewiseConstant, PolynomialControl

P1 = 53.6638


def cli_solve(problem: str, method: str, capsys) -> tuple[int, str]:
    code = main(["solve", problem, "--method", method])
    return code, capsys.readouterr().out


def number(text: str, key: str) -> float:
    return float(text.split(key, 1)[1].split()[0].rstrip(","))


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_solves_p1_at_its_defaults(method, capsys):
    code, out = cli_solve("cartpole_swingup", method, capsys)
    assert code == 0, out
    assert "Solve_Succeeded" in out
    J = number(out, "objective")
    error = number(out, "re-simulated final-state error")
    if method in ("single_shooting", "multiple_shooting"):
        assert J == pytest.approx(P1, abs=1e-3)
    elif method == "piecewise_constant":
        assert J >= P1 - 1e-3  # 10 segments of 5 held intervals: a subset of P1's controls
    else:  # polynomial controls (collocation at the points, cubics): the continuous optimum
        assert J == pytest.approx(P1, rel=0.01)  # measured 53.408 and 53.412
    assert error < 3e-2  # RK4 at h = 0.04: 5e-3 held, 2.2e-2 cubic; collocation 6e-6


def test_segments_follow_n():
    # segments of the largest divisor of N not above 5 intervals
    assert [PolynomialControl(N=n)._nseg for n in (50, 20, 12, 7, 1)] == [10, 4, 3, 7, 1]
    assert PiecewiseConstant(N=37)._nseg == 37
    assert repr(PolynomialControl(N=50)) == "PolynomialControl(N=50)"
    assert PolynomialControl(N=50).replace(N=49)._nseg == 49
    with pytest.raises(ValueError, match="multiple of segments = 10"):
        PolynomialControl(N=25, segments=10)


def test_one_cubic_cannot_swing_up_the_cart_pole():
    # the cause of the former default's failure (segments=1): no cubic over the horizon
    # reaches the upright state, even with 50 times the force
    sol = solve(get_problem("cartpole_swingup", u_max=1000.0), "polynomial", N=50, segments=1)
    assert not sol.success
    assert np.abs(sol.x[-1] - [0, np.pi, 0, 0]).max() > 0.1


def test_hjb_minimum_time_at_the_cli_defaults(capsys):
    code = main(["solve", "min_time_double_integrator", "--method", "hjb"])
    out = capsys.readouterr().out
    assert code == 0
    V = number(out, "V(x0)")
    assert V == pytest.approx(2.0, rel=0.03)  # measured 2.003
    assert "dt 0.12 s" in out  # two cells (0.06) per step at |u| = 1
    estimate = number(out, "error")
    assert 0 < estimate < 0.2  # measured 0.073: against 51 x 51 nodes
    assert "warning" in out  # 3.7 % > 2 %: the estimate says the grid is coarse


def test_hjb_lq_value_at_the_defaults_matches_riccati():
    ocp = OCP("scalar_lq")
    x = ocp.state("x")
    u = ocp.control("u", lb=-5, ub=5)  # inactive: |u*| <= 1.5 on the optimal path
    ocp.dynamics(x + u)
    ocp.running_cost(x**2 + u**2)
    ocp.terminal_cost(0.5 * x**2)
    ocp.initial_state([1.0])
    ocp.horizon(1.0)
    p0 = solve_ivp(lambda t, p: -(2 * p - p**2 + 1), (1, 0), [0.5], rtol=1e-12, atol=1e-12)
    J = p0.y[0, -1]
    sol = solve_ocp(ocp)
    V = float(sol.value([1.0]))
    assert V == pytest.approx(J, rel=0.01)  # measured +0.40 % (401 nodes, dt 0.005)
    assert sol.error_estimate == pytest.approx(abs(V - J), rel=1.0)  # measured 3.4e-3 vs 8.4e-3
