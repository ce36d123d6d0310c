"""LQR: Riccati solutions against analytic values, quadrature and the direct method."""

import numpy as np
import pytest
from scipy.linalg import expm

from nmpc.mpc import ModelPlant, closed_loop
from nmpc.mpc.lqr import (
    LQR,
    continuous_lqr,
    discrete_lqr,
    discrete_riccati_recursion,
    discretize,
    finite_horizon_lqr,
    linearize,
)
from nmpc.ocp.library import get_problem
from nmpc.transcription import solve

LQ = get_problem("linear_quadratic").meta


def test_scalar_continuous_lqr_is_analytic():
    # x' = a x + b u, cost q x^2 + r u^2: p = r (a + sqrt(a^2 + b^2 q / r)) / b^2
    a, b, q, r = 0.5, 2.0, 3.0, 0.7
    K, P = continuous_lqr([[a]], [[b]], [[q]], [[r]])
    p = r * (a + np.sqrt(a**2 + b**2 * q / r)) / b**2
    assert P[0, 0] == pytest.approx(p, rel=1e-12)
    assert K[0, 0] == pytest.approx(b * p / r, rel=1e-12)


def test_discretisation_against_quadrature():
    A, B, Q, R, dt = LQ["A"], LQ["B"], LQ["Q"], LQ["R"], 0.3
    Ad, Bd, Qd, Rd, Sd = discretize(A, B, Q, R, dt)
    np.testing.assert_allclose(Ad, expm(A * dt), atol=1e-12)
    # Gauss-Legendre quadrature (exact to ~1e-15 for these smooth integrands)
    nodes, weights = np.polynomial.legendre.leggauss(30)

    def integral(fn, a, b):
        s = 0.5 * (b - a) * nodes + 0.5 * (b + a)
        return 0.5 * (b - a) * sum(w * fn(si) for w, si in zip(weights, s, strict=True))

    def gamma(s):  # int_0^s e^{A r} B dr
        return integral(lambda r: expm(A * r) @ B, 0.0, s)

    np.testing.assert_allclose(Bd, gamma(dt), atol=1e-12)

    def integrand(s):  # [Phi(s), Gamma(s)] maps [x0; u] to x(s)
        M = np.hstack([expm(A * s), gamma(s)])
        return M.T @ Q @ M

    Mq = integral(integrand, 0.0, dt)
    np.testing.assert_allclose(Qd, Mq[:2, :2], atol=1e-12)
    np.testing.assert_allclose(Sd, Mq[:2, 2:], atol=1e-12)
    np.testing.assert_allclose(Rd, Mq[2:, 2:] + R * dt, atol=1e-12)


def test_discrete_recursion_converges_to_the_dare():
    Ad, Bd, Qd, Rd, Sd = discretize(LQ["A"], LQ["B"], LQ["Q"], LQ["R"], 0.1)
    K, P = discrete_lqr(Ad, Bd, Qd, Rd, Sd)
    Ks, Ps = discrete_riccati_recursion(Ad, Bd, Qd, Rd, np.zeros((2, 2)), 400, Sd)
    np.testing.assert_allclose(Ps[0], P, rtol=0, atol=1e-13)  # 400 steps: measured 1.3e-14
    np.testing.assert_allclose(Ks[0], K, rtol=0, atol=5e-14)  # measured 4.9e-15
    assert np.all(np.abs(np.linalg.eigvals(Ad - Bd @ K)) < 1)


def test_finite_horizon_riccati_matches_the_direct_method():
    ocp = get_problem("linear_quadratic")
    sched = finite_horizon_lqr(LQ["A"], LQ["B"], LQ["Q"], LQ["R"], LQ["Qf"], LQ["T"])
    J = LQ["x0"] @ sched.P[0] @ LQ["x0"]
    sol = solve(ocp, "polynomial", N=50, order=3, segments=10)
    assert sol.objective == pytest.approx(J, rel=8e-6)  # cubic controls: measured 8.3e-7
    # and its gain is the optimal feedback at t = 0: u*(0) = -K(0) x0 (measured 1.9e-4: the
    # cubic's error is largest at the segment ends)
    np.testing.assert_allclose(sol.control(0.0), -sched.gain(0.0) @ LQ["x0"], atol=2e-3)


def test_linearisation_of_the_quadrotor_at_hover():
    ocp = get_problem("quadrotor_hover")
    m = ocp.meta
    lin = linearize(ocp, m["xref"], m["uref"])
    # hover: z'' = sum(df)/m, x'' = g theta, y'' = -g phi
    assert lin.A[3, 7] == pytest.approx(9.81, abs=1e-12)  # exact derivatives: measured 0
    assert lin.A[4, 6] == pytest.approx(-9.81, abs=1e-12)
    np.testing.assert_allclose(lin.B[5], np.full(4, 1 / 0.027))
    np.testing.assert_allclose(lin.Ql, m["Q"])
    np.testing.assert_allclose(lin.Rl, m["R"])


@pytest.mark.parametrize("kind, dt", [("discrete", 0.05), ("continuous", 0.005)])
def test_lqr_controller_stabilises_the_quadrotor(kind, dt):
    ocp = get_problem("quadrotor_hover")
    m = ocp.meta
    ctrl = LQR.from_ocp(ocp, (m["xref"], m["uref"]), dt=dt, kind=kind)
    plant = ModelPlant(ocp)
    plant.reset(np.r_[0.8, 1.2, 0.9, np.zeros(9)])
    tr = closed_loop(ctrl, plant, duration=6.0)
    # settled after 6 s: measured 2.0e-8 m (discrete), 3.1e-9 m (continuous)
    assert np.linalg.norm(tr.x[-1, :3] - m["xref"][:3]) < 2e-7
    assert np.all((tr.u >= 0) & (tr.u <= 0.15))


def test_finite_horizon_lqr_controller_reproduces_the_riccati_cost():
    ocp = get_problem("linear_quadratic")
    ctrl = LQR.from_ocp(ocp, (np.zeros(2), np.zeros(1)), dt=0.001, kind="finite")
    plant = ModelPlant(ocp)
    plant.reset(LQ["x0"])
    tr = closed_loop(ctrl, plant, steps=3000)
    x, u = tr.x[:-1], tr.u
    J = 0.001 * np.sum(np.einsum("ki,ij,kj->k", x, LQ["Q"], x) + LQ["R"][0, 0] * u[:, 0] ** 2)
    J += tr.x[-1] @ LQ["Qf"] @ tr.x[-1]
    J_opt = LQ["x0"] @ ctrl.schedule.P[0] @ LQ["x0"]
    assert J == pytest.approx(J_opt, rel=2e-3)  # sampled at 1 kHz: measured 5.3e-4


def test_finite_horizon_gain_between_the_samples():
    """K(t) = R^-1 B' P(t) against scipy's Riccati sweep (rtol 1e-12): exact at the stored
    times, linearly interpolated between them."""
    from scipy.integrate import solve_ivp

    A, B, Q, R, Qf, T = (LQ[k] for k in ("A", "B", "Q", "R", "Qf", "T"))
    sched = finite_horizon_lqr(A, B, Q, R, Qf, T)
    G = B @ np.linalg.solve(R, B.T)

    def rhs(_, p):
        P = p.reshape(2, 2)
        return -(P @ A + A.T @ P - P @ G @ P + Q).ravel()

    ref = solve_ivp(rhs, (T, 0.0), Qf.ravel(), rtol=1e-12, atol=1e-13, dense_output=True).sol

    def error(t):
        return np.max(np.abs(sched.gain(t) - np.linalg.solve(R, B.T) @ ref(t).reshape(2, 2)))

    assert max(error(t) for t in sched.times) < 2e-9  # measured 2.0e-10
    # O(dt^2) between the 201 samples: measured 7.6e-3 (a held gain would be 0.17 off)
    assert max(error(t) for t in (sched.times[:-1] + sched.times[1:]) / 2) < 0.015
