"""Minimum principle: the indirect solver against Riccati and the bang-bang optimum, and the
checker on direct solutions (co-state from the gap multipliers against 2 P(t) x(t))."""

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nmpc.ocp import OCP
from nmpc.ocp.library import linear_quadratic, min_time_double_integrator
from nmpc.ocp.pontryagin import check_pontryagin, hamiltonian, solve_indirect
from nmpc.transcription import solve


@pytest.fixture(scope="module")
def riccati():
    """P(t) of -P' = A'P + PA - P B R^-1 B' P + Q, P(T) = Qf, as a function of t."""
    m = linear_quadratic().meta
    A, B, Q, R, Qf, T = m["A"], m["B"], m["Q"], m["R"], m["Qf"], m["T"]
    BRB = B @ np.linalg.solve(R, B.T)

    def rhs(_, p):
        P = p.reshape(2, 2)
        return -(A.T @ P + P @ A - P @ BRB @ P + Q).ravel()

    sol = solve_ivp(rhs, (T, 0.0), Qf.ravel(), rtol=1e-12, atol=1e-13, dense_output=True)
    return lambda t: sol.sol(t).reshape(2, 2)


@pytest.fixture(scope="module")
def direct():
    """Direct solutions of both problems by multiple shooting and collocation, N = 50, with
    held controls (the checks' tolerances are those of a piecewise-constant control)."""
    held = {"collocation": {"controls": "interval"}}
    return {
        (name, method): solve(make(), method, N=50, **held.get(method, {}))
        for name, make in [("lq", linear_quadratic), ("min_time", min_time_double_integrator)]
        for method in ["multiple_shooting", "collocation"]
    }


def test_indirect_lq_matches_riccati(riccati):
    ocp = linear_quadratic()
    x0 = ocp.meta["x0"]
    sol = solve_indirect(ocp)
    J_ref = x0 @ riccati(0.0) @ x0
    assert sol.success, sol.status
    assert hamiltonian(ocp.compile()).kind == "quadratic"
    assert abs(sol.objective - J_ref) / J_ref < 1e-7  # measured 1.2e-8
    np.testing.assert_allclose(sol.lam[0], 2 * riccati(0.0) @ x0, rtol=0, atol=1e-9)  # 9.3e-11
    assert np.ptp(sol.H) < 1e-10  # autonomous, fixed T: H constant; measured 1.3e-11


def test_indirect_parametric_initial_state(riccati):
    ocp = linear_quadratic()
    ocp.initial_state()
    with pytest.raises(ValueError, match="parametric initial state"):
        solve_indirect(ocp)
    x0 = np.array([0.3, 1.0])
    sol = solve_indirect(ocp, x0=x0)
    assert abs(sol.objective - x0 @ riccati(0.0) @ x0) < 1e-7  # measured 1.2e-8


def test_indirect_min_time_bang_bang():
    sol = solve_indirect(min_time_double_integrator())
    assert sol.success, sol.status
    # the switching-time equations are solved to round-off: measured 2.2e-15 and 8.9e-16
    assert abs(sol.T - 2.0) < 1e-13
    assert sol.switch_times.shape == (1,) and abs(sol.switch_times[0] - 1.0) < 1e-13
    assert np.all(sol.u[sol.t < 0.99] == -1) and np.all(sol.u[sol.t > 1.01] == 1)
    np.testing.assert_allclose(sol.H, -1.0, rtol=0, atol=1e-13)  # H = -dE/dT = -1; 1.8e-15
    np.testing.assert_allclose(sol.x[-1], 0.0, rtol=0, atol=1e-13)  # measured 2.7e-15


def test_indirect_min_time_from_direct_guess():
    """From (1, 1): u = -1 until t1 = v + sqrt(x + v^2/2), T = v + 2 sqrt(x + v^2/2).

    The default start (lam = 0) does not converge here; a direct solution does."""
    ocp = min_time_double_integrator()
    ocp.initial_state([1.0, 1.0])
    sol = solve_indirect(ocp, guess=solve(ocp, "collocation", N=20))
    root = np.sqrt(1.5)
    assert sol.success, sol.status
    assert abs(sol.T - (1 + 2 * root)) < 1e-13  # measured 3.1e-15
    np.testing.assert_allclose(sol.switch_times, [1 + root], rtol=0, atol=1e-13)  # 4.4e-16


def test_indirect_fixed_time_bang_bang_partial_endpoint():
    """min x1(T) with x2(T) = 0, T = 2, |u| <= 1: u = -1 then +1, switch at 1, J = -1."""
    ocp = OCP("fixed_time_bang")
    x = ocp.state("x", 2)
    u = ocp.control("u", lb=-1, ub=1)
    ocp.dynamics(ca.vertcat(x[1], u))
    ocp.terminal_cost(x[0])
    ocp.final_constraint(x[1])
    ocp.initial_state([0.0, 0.0])
    ocp.horizon(2.0)
    sol = solve_indirect(ocp)
    assert sol.success, sol.status
    assert abs(sol.objective + 1.0) < 1e-13  # measured 8.9e-16
    np.testing.assert_allclose(sol.switch_times, [1.0], rtol=0, atol=1e-13)  # measured 0
    # lam(T) = dE/dx + nu de/dx = (1, nu)
    np.testing.assert_allclose(sol.lam[-1], [1.0, sol.nu[0]], rtol=0, atol=1e-13)  # 0


def _quartic() -> OCP:
    ocp = OCP("quartic")
    x = ocp.state("x")
    u = ocp.control("u")
    ocp.dynamics(x + u)
    ocp.running_cost(x**2 + u**2 + 0.5 * u**4)
    ocp.terminal_cost(x**2)
    ocp.initial_state(1.0)
    ocp.horizon(1.0)
    return ocp


def _lq(u_max: float = np.inf, x_bound: float = np.inf, fixed_start: bool = True) -> OCP:
    """The library's LQ problem with optional control and state bounds or a free start."""
    m = linear_quadratic().meta
    ocp = OCP("lq_variant")
    x = ocp.state("x", 2, lb=-x_bound, ub=x_bound)
    u = ocp.control("u", lb=-u_max, ub=u_max)
    ocp.dynamics(ca.DM(m["A"]) @ x + ca.DM(m["B"]) @ u)
    ocp.running_cost(ca.bilin(ca.DM(m["Q"]), x, x) + ca.bilin(ca.DM(m["R"]), u, u))
    ocp.terminal_cost(ca.bilin(ca.DM(m["Qf"]), x, x))
    if fixed_start:
        ocp.initial_state(m["x0"])
    ocp.horizon(m["T"])
    return ocp


def _bounded_lq() -> OCP:
    return _lq(u_max=0.5)


@pytest.mark.parametrize(("make", "kind"), [(_quartic, "newton"), (_bounded_lq, "quadratic")])
def test_indirect_newton_and_clipped_match_collocation(make, kind):
    assert hamiltonian(make().compile()).kind == kind
    sol = solve_indirect(make())
    ref = solve(make(), "collocation", N=100)
    assert sol.success, sol.status
    # collocation at N = 100 is O(h^2) from the optimum: measured 2.2e-5 (bounded LQ)
    assert abs(sol.objective - ref.objective) / ref.objective < 5e-5
    if kind == "quadratic":  # the bound is active at the start
        assert np.isclose(sol.u.min(), -0.5) and np.isclose(sol.u.max(), 0.5)


@pytest.mark.parametrize("method", ["multiple_shooting", "collocation"])
def test_check_lq_direct(direct, riccati, method):
    sol = direct["lq", method]
    chk = check_pontryagin(sol, tol=2e-3)
    assert chk.passed, chk.summary()
    assert chk.autonomous and not chk.free_time
    assert chk.u_gap < 1e-5  # measured 1.2e-6 (both methods)
    assert chk.H_deviation < 1e-3  # measured 8.0e-4 (shooting), 2.5e-4 (collocation)
    lam_ref = np.array([2 * riccati(t) @ x for t, x in zip(sol.t, sol.x, strict=True)])
    assert np.max(np.abs(chk.lam - lam_ref)) < 1e-3  # O(h^2) of the held control: 6.5e-4


@pytest.mark.parametrize("method", ["multiple_shooting", "collocation"])
def test_check_min_time_direct(direct, method):
    chk = check_pontryagin(direct["min_time", method], tol=1e-4)
    assert chk.passed, chk.summary()
    assert chk.free_time and chk.H_ref == -1.0  # classical H = 1 + H = 0
    # measured u_gap 2.3e-8, H_deviation 3.1e-5 (shooting) and 7.4e-8 (collocation)
    assert chk.u_gap < 2.5e-7 and chk.H_deviation < 3e-4
    np.testing.assert_allclose(chk.nu, [1.0, -1.0], atol=3e-4)  # lam(T) = nu: 3.1e-5


def test_check_rejects_single_shooting():
    sol = solve(linear_quadratic(), "single_shooting", N=10)
    with pytest.raises(ValueError, match="gap"):
        check_pontryagin(sol)


def test_unsupported_problems_are_named():
    with pytest.raises(ValueError, match="free initial state"):
        solve_indirect(_lq(fixed_start=False))
    with pytest.raises(ValueError, match="state bounds"):
        solve_indirect(_lq(x_bound=5.0))
    constrained = linear_quadratic()
    constrained.path_constraint(constrained.x[0], ub=2.0)
    with pytest.raises(ValueError, match="path constraints"):
        solve_indirect(constrained)
    with pytest.raises(ValueError, match="path constraints"):
        check_pontryagin(solve(constrained, "multiple_shooting", N=10))
    one_sided = OCP("one_sided")
    x = one_sided.state("x", 2)
    u = one_sided.control("u", ub=1.0)
    one_sided.dynamics(ca.vertcat(x[1], u))
    one_sided.initial_state([1.0, 0.0])
    one_sided.final_state([0.0, 0.0])
    one_sided.minimize_time()
    with pytest.raises(ValueError, match="bang-bang.*unbounded"):
        solve_indirect(one_sided)


def test_check_fails_on_an_unconverged_solution():
    sol = solve(min_time_double_integrator(), "collocation", N=50, options={"max_iter": 5})
    assert not sol.success
    chk = check_pontryagin(sol, tol=1e-3)
    assert not chk.passed and (chk.u_gap > 1e-2 or chk.H_deviation > 1e-2)
