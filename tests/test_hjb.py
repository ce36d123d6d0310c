"""Semi-Lagrangian HJB solver: scalar LQ against Riccati, minimum-time double integrator."""

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nmpc.ocp.hjb import control_box, solve_finite_horizon, solve_min_time
from nmpc.ocp.models import double_integrator

# Scalar LQ: x' = a x + b u, cost int_0^T (q x^2 + r u^2) dt + s x(T)^2.
A, B, Q, R, S, T = 1.0, 1.0, 1.0, 1.0, 0.5, 1.0
LQ_GRID = np.linspace(-2.0, 2.0, 201)
LQ_CONTROLS = control_box(-5.0, 5.0, 81)
LQ_DT = 0.05

# Minimum time to the box |x|_inf <= R_TARGET for q'' = u, |u| <= 1.
R_TARGET = 0.05
MT_AXIS = np.linspace(-1.5, 1.5, 121)
MT_DT = 0.05


def di_numpy(x, u):
    return np.stack([x[:, 1], np.full(x.shape[0], u[0])], axis=-1)


def in_target(x):
    return np.max(np.abs(x), axis=-1) <= R_TARGET + 1e-12


def switching(x):
    """s > 0 above the switching curve x1 = -x2|x2|/2 (optimal u = -1), s < 0 below."""
    return x[..., 0] + x[..., 1] * np.abs(x[..., 1]) / 2


@pytest.fixture(scope="module")
def riccati():
    """p(t) of -p' = 2 a p - b^2 p^2 / r + q, p(T) = s, so that V(x, t) = p(t) x^2."""
    rhs = lambda t, p: -(2 * A * p - B**2 * p**2 / R + Q)  # noqa: E731
    return solve_ivp(rhs, (T, 0.0), [S], rtol=1e-10, atol=1e-12, dense_output=True).sol


@pytest.fixture(scope="module")
def lq():
    return solve_finite_horizon(
        lambda x, u: A * x + B * u,
        [LQ_GRID],
        LQ_CONTROLS,
        horizon=T,
        dt=LQ_DT,
        running_cost=lambda x, u: Q * x[:, 0] ** 2 + R * u[0] ** 2,
        terminal_cost=lambda x: S * x[:, 0] ** 2,
    )


@pytest.fixture(scope="module")
def min_time():
    grid = [MT_AXIS, MT_AXIS]
    return solve_min_time(di_numpy, grid, [-1.0, 0.0, 1.0], target=in_target, dt=MT_DT)


@pytest.mark.parametrize("t", [0.0, 0.5])
def test_lq_value_matches_riccati(lq, riccati, t):
    x = np.linspace(-1.0, 1.0, 21)
    p = riccati(t)[0]
    p_max = riccati(np.linspace(0.0, T, 101)).max()
    # Error budget: linear interpolation of the convex V = p x^2 overestimates it by at most
    # |V''| dx^2 / 8 = p dx^2 / 4 per step over K = (T - t) / dt steps; sampling u with
    # spacing du costs at most r (du / 2)^2 per unit time; Heun's foot with the trapezoidal
    # cost is second order in time (1.2e-3 at x = 1 on a very fine grid), bounded by dt^2.
    dx, du = LQ_GRID[1] - LQ_GRID[0], LQ_CONTROLS[1, 0] - LQ_CONTROLS[0, 0]
    K = round((T - t) / LQ_DT)
    budget = K * p_max * dx**2 / 4 + (T - t) * R * (du / 2) ** 2 + LQ_DT**2  # 0.011 at t = 0
    error = lq.value(x[:, None], t) - p * x**2
    assert np.max(np.abs(error)) <= budget


def test_lq_history_and_policy(lq, riccati):
    assert lq.times[-1] == pytest.approx(T, abs=1e-12) and lq.history.shape == (21, LQ_GRID.size)
    np.testing.assert_allclose(lq.history[-1], S * LQ_GRID**2)
    x = np.linspace(-1.0, 1.0, 9)
    p = riccati(0.0)[0]
    u = lq.policy(x[:, None])
    assert u.shape == (9, 1)
    # Continuous-time optimum -b p x / r, up to the one-step (sampled-data) bias
    # b^2 p^2 dt |x| / r and the control spacing.
    du = LQ_CONTROLS[1, 0] - LQ_CONTROLS[0, 0]
    tol = B**2 * p**2 * LQ_DT * np.abs(x) / R + du / 2
    assert np.all(np.abs(u[:, 0] + B * p * x / R) <= tol)


def test_min_time_value_double_integrator(min_time):
    assert min_time.converged and min_time.values.shape == (121, 121)
    # Exact minimum time to the origin: 2 from (+-1, 0), |x2| = 1 on the switching curve.
    # The target box saves about R_TARGET; the grid error is O(dx + dt) ~ 0.05.
    assert min_time.value([1.0, 0.0]) == pytest.approx(2.0, abs=0.05)  # measured 0.022
    assert min_time.value([-1.0, 0.0]) == pytest.approx(2.0, abs=0.05)
    # measured 2.2e-2 at (+-1, 0) and 3.7e-3 here
    assert min_time.value([0.5, -1.0]) == pytest.approx(1.0, abs=0.03)
    assert min_time.value([-0.5, 1.0]) == pytest.approx(1.0, abs=0.03)
    assert min_time.value([0.0, 0.0]) == 0.0


def test_min_time_policy_is_bang_bang_with_switching_curve(min_time):
    a = np.linspace(-1.0, 1.0, 41)
    x = np.stack(np.meshgrid(a, a, indexing="ij"), axis=-1).reshape(-1, 2)
    s = switching(x)
    far = (np.abs(s) > 0.2) & (np.max(np.abs(x), axis=1) > 0.2)
    assert far.sum() > 1000
    u = min_time.policy(x[far])[:, 0]
    np.testing.assert_array_equal(u, -np.sign(s[far]))


def rk4_step(x, u, h):
    """One RK4 step of q'' = u with the control held constant."""
    f = lambda z: np.array([z[1], u[0]])  # noqa: E731
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_min_time_feedback_stabilises_double_integrator(min_time):
    h, x, norms = 0.01, np.array([1.0, 0.0]), []
    for _ in range(300):  # 3 s of sample-and-hold feedback
        x = rk4_step(x, min_time.policy(x), h)
        norms.append(np.linalg.norm(x))
    k_reach = next(k for k, n in enumerate(norms) if n < 0.1)
    assert (k_reach + 1) * h <= 2.1  # the optimal time to the origin is 2 s: measured 1.88
    assert max(norms[k_reach:]) < 0.15  # chattering stays in the neighbourhood: 0.095


def test_casadi_dynamics_match_numpy(min_time):
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    f = ca.Function("f", [x, u], [double_integrator(x, u)])
    sol = solve_min_time(f, [MT_AXIS, MT_AXIS], [-1.0, 0.0, 1.0], target=in_target, dt=MT_DT)
    np.testing.assert_allclose(sol.values, min_time.values, rtol=1e-12)


def test_min_time_1d_exact_and_unreachable():
    grid = [np.linspace(-1.0, 1.0, 41)]
    sol = solve_min_time(
        lambda x, u: u * np.ones_like(x),
        grid,
        [-1.0, 1.0],
        target=lambda x: x[:, 0] <= -0.5,
        dt=0.05,
    )
    x = np.linspace(-0.5, 1.0, 16)
    # time = distance, exact on the grid: measured 4.4e-16
    np.testing.assert_allclose(sol.value(x[:, None]), x + 0.5, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(sol.policy(np.array([[0.3], [0.9]])), [[-1.0], [-1.0]])
    drift = solve_min_time(
        lambda x, u: np.ones_like(x),
        grid,
        [0.0],
        target=lambda x: x[:, 0] <= -0.5,
        dt=0.05,
        max_time=2.0,
    )
    assert drift.converged and np.all(np.isinf(drift.values[grid[0] > -0.5]))


def test_interpolant_is_exact_for_multilinear_functions_in_3d():
    x = ca.SX.sym("x", 3)
    E = ca.Function("E", [x], [x[0] + 2 * x[1] * x[2] - x[0] * x[1] * x[2]])
    grid = [np.linspace(-1.0, 1.0, 5), np.array([-2.0, -0.5, 0.0, 1.5, 2.0]), np.linspace(0, 1, 3)]
    zero = lambda x, u: np.zeros_like(x)  # noqa: E731
    sol = solve_finite_horizon(zero, grid, [0.0], horizon=0.1, dt=0.1, terminal_cost=E)
    pts = np.random.default_rng(1).uniform([-1, -2, 0], [1, 2, 1], size=(200, 3))
    exact = pts[:, 0] + 2 * pts[:, 1] * pts[:, 2] - pts[:, 0] * pts[:, 1] * pts[:, 2]
    np.testing.assert_allclose(sol.value(pts), exact, atol=1e-12)
    assert sol.value([5.0, 0.0, 0.0]) == pytest.approx(1.0, abs=1e-12)  # clamped onto x1 = 1


def test_control_box_samples_tensor_grid():
    u = control_box([-1.0, 0.0], [1.0, 2.0], [3, 2])
    np.testing.assert_array_equal(u, [[-1, 0], [-1, 2], [0, 0], [0, 2], [1, 0], [1, 2]])


def test_bad_input_gives_clear_errors(min_time):
    axis = np.linspace(-1.0, 1.0, 5)
    kw = dict(horizon=1.0, dt=0.1)
    with pytest.raises(ValueError, match="1 to 3 axes"):
        solve_finite_horizon(lambda x, u: x, [axis] * 4, [0.0], **kw)
    with pytest.raises(ValueError, match="list of axes"):
        solve_finite_horizon(lambda x, u: x, axis, [0.0], **kw)
    with pytest.raises(ValueError, match="strictly increasing"):
        solve_finite_horizon(lambda x, u: x, [axis[::-1]], [0.0], **kw)
    with pytest.raises(TypeError, match="dynamics must be a callable"):
        solve_finite_horizon("x' = u", [axis], [0.0], **kw)
    with pytest.raises(ValueError, match=r"dynamics returned shape \(5,\).*expected \(5, 1\)"):
        solve_finite_horizon(lambda x, u: x[:, 0], [axis], [0.0], **kw)
    with pytest.raises(ValueError, match="controls must be"):
        solve_finite_horizon(lambda x, u: x, [axis], np.zeros((2, 2, 2)), **kw)
    with pytest.raises(ValueError, match="positive"):
        solve_finite_horizon(lambda x, u: x, [axis], [0.0], horizon=1.0, dt=0.0)
    with pytest.raises(ValueError, match="scheme"):
        solve_finite_horizon(lambda x, u: x, [axis], [0.0], scheme="rk4", **kw)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u")
    with pytest.raises(ValueError, match=r"inputs of sizes \(1, 1\)"):
        solve_finite_horizon(ca.Function("f", [x, u], [x]), [axis], [0.0], **kw)
    with pytest.raises(ValueError, match="no grid node"):
        solve_min_time(di_numpy, [axis, axis], [-1.0, 1.0], target=lambda x: x[:, 0] > 5, dt=0.1)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        min_time.value([1.0, 0.0, 0.0])
