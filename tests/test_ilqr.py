"""iLQR with its passes as CasADi Functions (issue 10) against a NumPy recursion and the NLP."""

import numpy as np
import pytest

from nmpc.mpc.ilqr import ILQR
from nmpc.ocp.library import get_problem
from nmpc.transcription import solve

X0 = np.array([2.1, -0.1, np.pi / 2 + 0.1, 1.2])


def numpy_backward_pass(A, B, g, H, U, Vx, Vxx, mu, u_lb, u_ub):
    """The textbook recursion (the module docstring's formulas), stage by stage in NumPy."""
    N, nx = A.shape[0], A.shape[1]
    nu = B.shape[2]
    K, k, dV = np.zeros((N, nu, nx)), np.zeros((N, nu)), 0.0
    for i in range(N - 1, -1, -1):
        Qx, Qu = g[i, :nx] + A[i].T @ Vx, g[i, nx:] + B[i].T @ Vx
        Qxx = H[i, :nx, :nx] + A[i].T @ Vxx @ A[i]
        Quu = H[i, nx:, nx:] + B[i].T @ Vxx @ B[i] + mu * np.eye(nu)
        Qux = H[i, nx:, :nx] + B[i].T @ Vxx @ A[i]
        kk, KK = -np.linalg.solve(Quu, Qu), -np.linalg.solve(Quu, Qux)
        clamped = ((U[i] <= u_lb + 1e-12) & (kk < 0)) | ((U[i] >= u_ub - 1e-12) & (kk > 0))
        kk[clamped], KK[clamped] = 0.0, 0.0
        K[i], k[i] = KK, kk
        Vx = Qx + KK.T @ Quu @ kk + KK.T @ Qu + Qux.T @ kk
        Vxx = Qxx + KK.T @ Quu @ KK + KK.T @ Qux + Qux.T @ KK
        Vxx = 0.5 * (Vxx + Vxx.T)
        dV += kk @ Qu + 0.5 * kk @ Quu @ kk
    return K, k, dV


def test_the_compiled_backward_pass_is_the_numpy_recursion():
    ocp = get_problem("car_circle")
    ctrl = ILQR(ocp, N=20, dt=0.05)
    N, nx, nu = ctrl.N, ctrl.nx, ctrl.nu
    rng = np.random.default_rng(1)
    U = ocp.compile().u_guess + 0.3 * rng.standard_normal((N, nu))
    U[3, 1] = ocp.compile().u_ub[1]  # a control at its bound
    ro, it = ctrl._rollout, ctrl._iterate
    R, RT = ctrl._references(0.2)
    times = 0.2 + ctrl.dt * np.arange(N)
    for f in (ro, it):
        f.inputs["x0"][:], f.inputs["t"][:, 0], f.inputs["R"][:], f.inputs["rT"][:] = (
            X0,
            times,
            R,
            RT,
        )
    ro.inputs["U"][:], ro.inputs["alpha"][:] = U, 1.0
    ro()
    X = ro.outputs["X_roll"].copy()
    it.inputs["X"][:], it.inputs["U"][:], it.inputs["mu"][:] = X, U, 1e-3
    it()
    # the stage derivatives, reshaped for the NumPy recursion
    A, B, g, H = (np.array(v) for v in ctrl.derivatives(X[:-1].T, U.T, times[None, :], R.T))
    A = A.reshape(nx, N, nx).transpose(1, 0, 2)
    B = B.reshape(nx, N, nu).transpose(1, 0, 2)
    H = H.reshape(nx + nu, N, nx + nu).transpose(1, 0, 2)
    _, Vx, Vxx = (np.array(v) for v in ctrl._terminal(X[-1], RT))
    K, k, dV = numpy_backward_pass(
        A, B, g.T, H, U, Vx.ravel(), Vxx, 1e-3, ocp.compile().u_lb, ocp.compile().u_ub
    )
    K_cas = it.outputs["K"].reshape(N, nx, nu).transpose(0, 2, 1)  # vec(K_k) is column-major
    # measured: 2e-15 (K), 4e-15 (k), 1e-15 relative (dV); tolerance 10x
    np.testing.assert_allclose(K_cas, K, atol=2e-14)
    np.testing.assert_allclose(it.outputs["k"], k, atol=4e-14)
    assert float(it.outputs["dV"][0]) == pytest.approx(dV, rel=1e-14)
    assert it.outputs["k"][3, 1] <= 0.0  # at its upper bound no step pushes further out


def test_ilqr_converges_to_the_multiple_shooting_optimum():
    """iLQR and multiple shooting solve the same RK4-discretised problem: measured
    |u - u_ms| 2.5e-6 and relative cost gap 2e-11 (iLQR stops on a 1e-8 relative decrease);
    tolerances 10x."""
    ocp = get_problem("car_circle")
    res = ILQR(ocp, N=20, dt=0.05).plan(X0)
    sol = solve(ocp, "multiple_shooting", N=20, x0=X0, options={"tol": 1e-12})
    assert res.converged and sol.success
    np.testing.assert_allclose(res.u, sol.u, atol=2.5e-5)
    assert res.cost == pytest.approx(sol.objective, rel=2e-10)
    np.testing.assert_allclose(res.x, sol.x, atol=2.5e-5)
