"""Collocation with controls at the collocation points (issue 13, item 1) and what works with it.

References: the Riccati equation integrated by scipy (LQ values and the optimal feedback),
the minimum-time double integrator's T* = 2, and held-control collocation as a second method.
"""

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_transcriptions import riccati_cost

from nmpc import MPC, ModelPlant, closed_loop
from nmpc.ocp import OCP
from nmpc.ocp.library import get_problem
from nmpc.transcription import solve
from nmpc.transcription.collocation import lagrange_basis

TIGHT = {"tol": 1e-12}  # Ipopt's tolerance, below the discretisation errors measured here


def scalar_lq(u_max: float | None = None) -> OCP:
    """x' = x + u, J = int_0^1 (x^2 + u^2) dt + x(1)^2 / 2, x(0) = 1: a smooth optimal control."""
    ocp = OCP("scalar_lq")
    x = ocp.state("x")
    u = ocp.control("u", lb=None if u_max is None else -u_max, ub=u_max)
    ocp.dynamics(x + u)
    ocp.running_cost(x**2 + u**2)
    ocp.terminal_cost(0.5 * x**2)
    ocp.initial_state([1.0])
    ocp.horizon(1.0)
    return ocp


def scalar_riccati():
    """p(t) of -p' = 2 p - p^2 + 1, p(1) = 1/2 (scipy): V(x, t) = p(t) x^2, u* = -p x."""
    out = solve_ivp(
        lambda t, p: -(2 * p - p**2 + 1),
        (1.0, 0.0),
        [0.5],
        rtol=1e-13,
        atol=1e-13,
        dense_output=True,
    )
    return out.sol


def orders(errors) -> np.ndarray:
    """Observed orders log2(e_N / e_2N)."""
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


@pytest.mark.parametrize(("scheme", "theory"), [("legendre", 6), ("radau", 5)])
def test_controls_at_the_points_converge_with_the_order_of_the_scheme(scheme, theory):
    J = scalar_riccati()(0.0)[0]
    errors, held = [], []
    for N in (5, 10, 20):
        pts = solve(scalar_lq(), "collocation", N=N, scheme=scheme, options=TIGHT)
        box = solve(scalar_lq(), "collocation", N=N, scheme=scheme, controls="interval")
        assert pts.success and box.success
        errors.append(abs(pts.objective - J))
        held.append(abs(box.objective - J))
    print(f"\n{scheme}-3 objective errors at N = 5, 10, 20: points {errors}, held {held}")
    # measured: Legendre 4.0e-9, 6.2e-11, 9.8e-13 (orders 6.0, 6.0); Radau 3.0e-7, 9.3e-9,
    # 2.9e-10 (5.0, 5.0); held 1.2e-2, 2.9e-3, 7.3e-4 (order 2.0) for both
    assert errors[-1] <= 1e-8
    np.testing.assert_allclose(orders(errors), theory, atol=0.3)
    np.testing.assert_allclose(orders(held), 2.0, atol=0.2)
    assert min(orders(errors)) > max(orders(held)) + 2


@pytest.mark.parametrize(("scheme", "theory"), [("legendre", 6), ("radau", 5)])
def test_the_order_holds_on_the_two_state_library_problem(scheme, theory):
    ocp = get_problem("linear_quadratic")
    J = riccati_cost(ocp.meta)
    errors = [
        abs(solve(ocp, "collocation", N=N, scheme=scheme, options=TIGHT).objective - J)
        for N in (5, 10, 20)
    ]
    # measured: Legendre 5.5e-7, 8.6e-9, 1.4e-10 (6.0, 6.0); Radau 3.2e-4, 1.1e-5, 3.5e-7
    # (4.9, 5.0): the damped oscillator over 3 s has a larger error constant
    np.testing.assert_allclose(orders(errors), theory, atol=0.3)


def test_the_control_is_the_polynomial_through_the_points():
    p = scalar_riccati()
    sol = solve(scalar_lq(), "collocation", N=20, options=TIGHT)
    nlp = sol.nlp
    # at the collocation points, control(t) returns the NLP's control values
    slots = [s for s in nlp.w_slots if s.kind == "u"]
    assert len(slots) == 20 * 3
    taus = np.array([s.tau for s in slots])
    values = np.array([sol.result.w[s.index[0]] for s in slots]) * nlp.u_scale[0]
    np.testing.assert_allclose(sol.control(sol.t[0] + taus * sol.T)[:, 0], values, atol=1e-12)
    # between them it follows the continuous optimum u* = -p(t) x*(t)
    t = np.linspace(0.0, 1.0, 201)
    u_star = -p(t)[0] * sol.state(t)[:, 0]
    # measured 2.3e-5 (held controls: 6.2e-2); the state itself is interpolated linearly
    assert np.max(np.abs(sol.control(t)[:, 0] - u_star)) < 2e-4
    # the basis is the Lagrange basis of the points
    c = np.array(ca.collocation_points(3, "legendre"))
    B = np.array(lagrange_basis(c, c))
    np.testing.assert_allclose(B, np.eye(3), atol=1e-14)


def test_free_time_and_a_bang_bang_control_at_the_points():
    sol = solve(get_problem("min_time_double_integrator"), "collocation", N=50)
    assert sol.success, sol.status
    assert sol.nlp.method.at_points
    assert sol.T == pytest.approx(2.0, abs=1e-3)  # measured |T - 2| = 3e-9
    # the bounds hold at the collocation points, where the control is defined
    u = np.array([sol.result.w[s.index[0]] for s in sol.nlp.w_slots if s.kind == "u"])
    assert np.all(np.abs(u) <= 1 + 1e-8)


def test_references_are_sampled_at_the_points_and_tracked():
    def tracking():
        ocp = OCP("tracking")
        x = ocp.state("x")
        u = ocp.control("u")
        r = ocp.reference("r", np.sin)
        ocp.dynamics(u)
        ocp.running_cost((x - r) ** 2 + 1e-6 * u**2)
        ocp.initial_state(0.0)
        ocp.horizon(3.0)
        return ocp

    pts = solve(tracking(), "collocation", N=30)
    held = solve(tracking(), "collocation", N=30, controls="interval")
    assert pts.success and held.success
    c = np.array(ca.collocation_points(3, "legendre"))
    points = ((np.arange(30)[:, None] + c[None, :]) / 30).ravel()
    assert np.all(np.isin(np.round(points, 12), np.round(pts.nlp.reference_taus, 12)))
    # u = cos t tracks exactly at the cost 1e-6 int_0^3 cos^2 = 1e-6 (3/2 + sin(6)/4), an upper
    # bound of the optimum (trading a little tracking for less control lowers it slightly)
    bound = 1e-6 * (1.5 + np.sin(6.0) / 4)
    assert bound * (1 - 5e-3) < pts.objective <= bound * (1 + 1e-9)  # measured -0.07 %
    assert held.objective > 1.1 * bound  # measured +15 %: a held control cannot follow cos t


def test_mpc_defaults_to_held_controls_and_takes_controls_at_the_points():
    ocp = get_problem("cartpole_mpc")
    held = MPC(ocp, "collocation", N=20, dt=0.05)
    assert held.method.controls == "interval"
    # max_time=None: the iteration counts below are of converged solves (the default
    # deadline caps the cold first solve on a busy machine)
    ctrl = MPC(
        ocp,
        "collocation",
        N=20,
        dt=0.05,
        controls="points",
        path_at_collocation_points=True,
        max_time=None,
    )
    nlp = ctrl.nlp
    # the warm-start shift moves every control at a collocation point by one interval
    u = sorted((s for s in nlp.w_slots if s.kind == "u"), key=lambda s: s.tau)
    w = np.arange(nlp.nw, dtype=float)
    shifted = nlp.shift_w @ w
    d = 3
    for a, b in zip(u[:-d], u[d:], strict=True):
        assert shifted[a.index[0]] == w[b.index[0]]
    # a closed loop with the soft track limit (slacks at the points too) and the shift
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    trace = closed_loop(ctrl, plant, steps=30)
    assert trace.success.all()
    iterations = trace.iterations
    assert np.median(iterations[1:]) < iterations[0]  # the shifted warm start pays
    assert abs(trace.x[-1, 1]) > 2.0  # the pole is swinging up
