"""Constraints written as comparisons (issue 13, item 3), checked by solving against the
analytic optimum of a projection: min sum_i (u_i - c_i)^2 (held for T = 1) under one
constraint is the Euclidean projection of c onto the constraint set."""

import casadi as ca
import numpy as np
import pytest

from nmpc.ocp import OCP, bounded
from nmpc.transcription import solve


def projection(c=(1.0, 1.0)):
    """x' = u0 + u1 (only to have a state), J = int_0^1 |u - c|^2."""
    ocp = OCP("projection")
    x = ocp.state("x")
    u = ocp.control("u", 2)
    ocp.dynamics(u[0] + u[1] + 0 * x)
    ocp.running_cost((u[0] - c[0]) ** 2 + (u[1] - c[1]) ** 2)
    ocp.initial_state([0.0])
    ocp.horizon(1.0)
    return ocp, x, u


def optimum(ocp):
    sol = solve(ocp, "multiple_shooting", N=4)
    assert sol.success, sol.status
    return sol.objective, sol.u[0]


@pytest.mark.parametrize(
    ("make", "J", "u"),
    [
        # the silent bug: u0 + u1 <= 1 holds as stated, u = (1/2, 1/2)
        (lambda u: u[0] + u[1] <= 1, 0.5, [0.5, 0.5]),
        (lambda u: u[0] + u[1] >= 3, 0.5, [1.5, 1.5]),
        (lambda u: u[0] == 2 * u[1], 0.2, [1.2, 0.6]),
        (lambda u: 0.5 >= u[0], 0.25, [0.5, 1.0]),  # a constant on the left
        (lambda u: u[0] <= u[1] - 1, 0.5, [0.5, 1.5]),  # expressions on both sides
        (lambda u: u < 0.5, 0.5, [0.5, 0.5]),  # entrywise for a vector; < reads as <=
        (lambda u: u <= ca.DM([0.2, 0.3]), 0.64 + 0.49, [0.2, 0.3]),
        (lambda u: [u[0] <= 0.5, u[1] >= 1.5], 0.5, [0.5, 1.5]),  # a list of comparisons
        (lambda u: ca.logic_and(u[0] <= 0.5, u[1] <= 0.5), 0.5, [0.5, 0.5]),
        (lambda u: bounded(-1.0, u[0] - u[1], -0.5), 0.125, [0.75, 1.25]),
        (lambda u: bounded([0, 0], u, [0.1, 2]), 0.81, [0.1, 1.0]),
    ],
)
def test_path_constraints_as_comparisons(make, J, u):
    ocp, _, uu = projection()
    ocp.path_constraint(make(uu))
    got_J, got_u = optimum(ocp)
    assert got_J == pytest.approx(J, abs=1e-7)  # measured 1e-10: a QP
    np.testing.assert_allclose(got_u, u, atol=1e-6)


def test_a_soft_comparison_is_an_exact_penalty():
    ocp, _, u = projection()
    ocp.path_constraint(u[0] + u[1] <= 1, soft=True, weight=1e3)
    got_J, got_u = optimum(ocp)
    np.testing.assert_allclose(got_u, [0.5, 0.5], atol=1e-6)  # exact: weight > multiplier 1


@pytest.mark.parametrize(
    ("make", "xT"),
    [
        (lambda x: x >= 2, 2.0),
        (lambda x: x == 2, 2.0),
        (lambda x: 3 <= x, 3.0),
        (lambda x: bounded(2.5, x, 4), 2.5),
        (lambda x: ca.logic_and(x >= 2, x <= 4), 2.0),
    ],
)
def test_final_constraints_as_comparisons(make, xT):
    ocp = OCP("push")
    x = ocp.state("x")
    u = ocp.control("u")
    ocp.dynamics(u)
    ocp.running_cost(u**2)  # J = x(T)^2 with u = x(T) constant
    ocp.initial_state([0.0])
    ocp.final_constraint(make(x))
    ocp.horizon(1.0)
    sol = solve(ocp, "multiple_shooting", N=4)
    assert sol.success
    assert sol.x[-1, 0] == pytest.approx(xT, abs=1e-7)
    assert sol.objective == pytest.approx(xT**2, abs=1e-6)


def test_if_else_stays_allowed():
    ocp, x, u = projection()
    ocp.path_constraint(ca.if_else(u[0] > 0, u[0], -u[0]), ub=0.5)  # |u0| <= 1/2
    got_J, got_u = optimum(ocp)
    assert got_u[0] == pytest.approx(0.5, abs=1e-6)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda u: (u[0] <= 1) * 2, "'<=' is used as a number"),
        (lambda u: (u[0] + u[1] <= 1) + 0.5, "'<=' is used as a number"),
        (lambda u: ca.sqrt(u[0] == 1), "'==' is used as a number"),
        (lambda u: (u[0] <= u[1]) <= 1, "'<=' is used as a number"),
        (lambda u: u[0] != 1, "'!=' does not state a constraint"),
        (lambda u: ca.logic_or(u[0] <= 1, u[1] <= 1), "'or' does not state a constraint"),
        (lambda u: ca.logic_not(u[0] <= 1), "'not' does not state a constraint"),
        (lambda u: ca.vertcat(u[0] <= 1, u[1]), "mixes comparisons with plain expressions"),
        (lambda u: bounded(0, u[0] <= 1, 2), "'<=' is used as a number"),
    ],
)
def test_other_logic_is_rejected_by_name(make, match):
    ocp, _, u = projection()
    with pytest.raises(ValueError, match=match):
        ocp.path_constraint(make(u))
    with pytest.raises(ValueError, match=match):
        ocp.final_constraint(make(u))


def test_a_comparison_with_bounds_is_rejected():
    ocp, x, u = projection()
    with pytest.raises(ValueError, match="do not pass lb or ub"):
        ocp.path_constraint(u[0] <= 1, ub=2)
    with pytest.raises(ValueError, match="do not pass lb or ub"):
        ocp.final_constraint(x >= 1, lb=0)
    with pytest.raises(ValueError, match="infeasible bounds"):
        ocp.path_constraint(bounded(1, u[0], 0))


def test_plain_expressions_keep_their_bounds():
    ocp, x, u = projection(c=(2.0, 1.0))
    ocp.path_constraint(u[0] - 1)  # h <= 0
    ocp.path_constraint(u[1], lb=-1, ub=0.25)
    assert np.isinf(ocp.path[0].lb[0]) and ocp.path[0].ub[0] == 0.0
    assert (ocp.path[1].lb[0], ocp.path[1].ub[0]) == (-1.0, 0.25)
    got_J, got_u = optimum(ocp)
    np.testing.assert_allclose(got_u, [1.0, 0.25], atol=1e-6)
    assert got_J == pytest.approx(1.0 + 0.75**2, abs=1e-7)


def test_maximize_reports_the_objective_in_the_users_sign():
    # max x(T) - int u^2 / 2 over x' = u, T = 2: u = 1 throughout, value T - T / 2 = 1
    ocp = OCP("reach")
    x = ocp.state("x")
    u = ocp.control("u", lb=-5, ub=5)
    ocp.dynamics(u)
    ocp.maximize(x)
    ocp.running_cost(0.5 * u**2)
    ocp.initial_state([0.0])
    ocp.horizon(2.0)
    sol = solve(ocp, "collocation", N=10)
    assert sol.success
    assert sol.objective == pytest.approx(1.0, abs=1e-8)  # a QP: measured 1e-13
    assert sol.result.f == pytest.approx(-1.0, abs=1e-8)  # what Ipopt minimised
    np.testing.assert_allclose(sol.u[:, 0], 1.0, atol=1e-7)
    with pytest.raises(ValueError, match="maximised expression must be scalar"):
        ocp.maximize(ca.vertcat(x, x))
