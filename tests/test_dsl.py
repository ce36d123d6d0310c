"""The DSL: the lecture's four problem types as short declarations, against analytic optima."""

import casadi as ca
import numpy as np
import pytest

from nmpc.ocp import OCP, sampled
from nmpc.transcription import solve


def test_minimum_time():
    ocp = OCP("min_time")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1, lb=-1, ub=1)
    ocp.dynamics(ca.vertcat(x[1], u))
    ocp.initial_state([1, 0])
    ocp.final_state([0, 0])
    ocp.minimize_time(lb=0.5, ub=5, guess=3)  # J = t_f
    sol = solve(ocp, "collocation", N=40)
    assert sol.T == pytest.approx(2.0, abs=3e-7)  # T* = 2 (bang-bang, one switch): 2.6e-8


def test_terminal_control():
    # x' = u, |u| <= 1, J = H (x(T) - r)^2 with r out of reach: x(T) = T, J = H (r - T)^2
    ocp = OCP("terminal")
    x = ocp.state("x")
    u = ocp.control("u", lb=-1, ub=1)
    ocp.dynamics(u)
    ocp.terminal_cost(2.0 * (x - 3.0) ** 2)
    ocp.initial_state(0.0)
    ocp.horizon(2.0)
    sol = solve(ocp, "multiple_shooting", N=20)
    assert sol.x[-1, 0] == pytest.approx(2.0, abs=7e-8)  # measured 6.6e-9 (Ipopt's bound push)
    assert sol.objective == pytest.approx(2.0 * 1.0**2, rel=1.5e-7)  # measured 1.3e-8


def test_minimum_effort():
    # rest to rest over 1 m in 1 s: u* = 6 - 12 t, J* = int u^2 = 12
    ocp = OCP("effort")
    x = ocp.state("x", 2)
    u = ocp.control("u")
    ocp.dynamics(ca.vertcat(x[1], u))
    ocp.running_cost(u**2)
    ocp.initial_state([0, 0])
    ocp.final_state([1, 0])
    ocp.horizon(1.0)
    sol = solve(ocp, "polynomial", N=20, order=1, segments=1)
    assert sol.objective == pytest.approx(12.0, rel=1e-12)  # linear controls are exact: 3e-16
    t = np.linspace(0, 1, 11)
    np.testing.assert_allclose(sol.control(t)[:, 0], 6 - 12 * t, rtol=0, atol=1e-12)  # 2.2e-15


def test_tracking_time_varying_reference():
    # x' = u tracking r(t) = sin t from x(0) = 0 = r(0): u = cos t tracks exactly, J -> 0
    def tracking(signal):
        ocp = OCP("tracking")
        x = ocp.state("x")
        u = ocp.control("u")
        r = ocp.reference("r", signal)
        ocp.dynamics(u)
        ocp.running_cost((x - r) ** 2 + 1e-6 * u**2)
        ocp.initial_state(0.0)
        ocp.horizon(3.0)
        return ocp

    ts = np.linspace(0, 3, 301)
    a = solve(tracking(np.sin), "collocation", N=30)
    b = solve(tracking((ts, np.sin(ts))), "collocation", N=30)
    # the 1e-6 u^2 weight keeps J* from 0 and x from sin t: measured 1.6e-6 and 8.3e-4
    assert a.objective < 1e-5
    np.testing.assert_allclose(a.x[:, 0], np.sin(a.t), rtol=0, atol=1e-3)
    # function vs sampled array (linear interpolation at 0.01 s): measured 3.1e-6
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=3e-5)
    # the reference is sampled exactly at the collocation points and the terminal node
    c = np.array(ca.collocation_points(3, "legendre"))
    expected = np.append((np.arange(30)[:, None] + c[None, :]).ravel() / 30, 1.0)
    np.testing.assert_allclose(a.nlp.reference_taus, np.sort(expected), atol=1e-12)


def test_parametric_initial_state_and_parameters():
    ocp = OCP("param")
    x = ocp.state("x")
    u = ocp.control("u")
    a = ocp.parameter("a", value=-1.0)
    ocp.dynamics(a * x + u)
    ocp.running_cost(x**2 + u**2)
    ocp.initial_state()  # x0 set at solve time
    ocp.horizon(20.0)
    J1 = solve(ocp, "multiple_shooting", N=200, x0=[1.0]).objective
    J2 = solve(ocp, "multiple_shooting", N=200, x0=[2.0], params={"a": -1.0}).objective
    # scalar ARE for a = -1, b = q = r = 1: p = -1 + sqrt(2); J = p x0^2
    assert J1 == pytest.approx(np.sqrt(2) - 1, rel=1e-3)  # RK4 at h = 0.1 and T = 20: 2.5e-4
    # J is quadratic in x0: measured exactly 4 J1; 1e-9 leaves room for Ipopt's iterates
    assert J2 == pytest.approx(4 * J1, rel=1e-9)


def test_sampled_signal_interpolates():
    s = sampled([0, 1, 2], [[0, 0], [1, 2], [2, 4]])
    np.testing.assert_allclose(s(np.array([0.5, 1.5, 3.0])), [[0.5, 1], [1.5, 3], [2, 4]])


@pytest.mark.parametrize("method", ["single_shooting", "multiple_shooting", "collocation"])
def test_free_initial_state_keeps_its_bounds(method):
    # x' = v, v' = u with v >= 0.5 and a cost pulling v down: v(t0) = 0.5 (and x(t0) free)
    ocp = OCP("free_start")
    x = ocp.state("x", 2, lb=[-10, 0.5], ub=[10, 10])
    u = ocp.control("u", lb=-1, ub=1)
    ocp.dynamics(ca.vertcat(x[1], u))
    ocp.running_cost(x[0] ** 2 + x[1] ** 2)
    ocp.horizon(1.0)
    sol = solve(ocp, method, N=10)
    assert sol.x[:, 1].min() >= 0.5 - 1e-6
    assert sol.x[0, 1] == pytest.approx(0.5, abs=1e-6)  # Ipopt's bound push: measured 1.0e-7


def test_vector_signal_with_as_many_samples_as_entries():
    from nmpc.ocp.signals import as_signal

    s = as_signal(lambda t: np.array([np.sin(t), 10 + np.cos(t)]))
    np.testing.assert_allclose(s(np.array([0.0, 1.0])), [[0, 11], [np.sin(1), 10 + np.cos(1)]])
