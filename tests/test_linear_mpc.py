"""LinearMPC: the condensed QP against LQR, an independent sparse QP, and MPC on the same OCP."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

from nmpc.mpc import MPC
from nmpc.mpc.linear import LinearMPC
from nmpc.ocp import OCP, models
from nmpc.ocp.library import get_problem

DT, N = 0.05, 20


def triple_integrator() -> tuple[np.ndarray, np.ndarray]:
    """6 states (3 positions, 3 velocities), 3 accelerations, held over DT: exact ZOH."""
    Ac = np.zeros((6, 6))
    Ac[:3, 3:] = np.eye(3)
    Bc = np.vstack([np.zeros((3, 3)), np.eye(3)])
    E = expm(np.block([[Ac, Bc], [np.zeros((3, 9))]]) * DT)
    return E[:6, :6], E[:6, 6:]


A, B = triple_integrator()
Q, R = np.diag([10.0, 10, 10, 1, 1, 1]), 0.1 * np.eye(3)
V_MAX, U_MAX = 0.5, 1.0


def sparse_qp_first_control(x0, P, u_max=U_MAX, v_max=V_MAX) -> np.ndarray:
    """The same MPC problem written independently, states as variables (not condensed),
    solved by Ipopt to 1e-12."""
    X = ca.SX.sym("X", 6, N + 1)
    U = ca.SX.sym("U", 3, N)
    J = sum(ca.bilin(ca.DM(Q), X[:, k]) + ca.bilin(ca.DM(R), U[:, k]) for k in range(N))
    J += ca.bilin(ca.DM(P), X[:, N])
    g = [X[:, 0] - x0] + [X[:, k + 1] - (ca.DM(A) @ X[:, k] + ca.DM(B) @ U[:, k]) for k in range(N)]
    w = ca.vertcat(ca.vec(X), ca.vec(U))
    lbx = np.r_[np.tile([-np.inf] * 3 + [-v_max] * 3, N + 1), -u_max * np.ones(3 * N)]
    ubx = -lbx
    lbx[:6], ubx[:6] = -np.inf, np.inf  # x_0 is measured: no bound on it
    S = ca.nlpsol(
        "qp",
        "ipopt",
        {"x": w, "f": J, "g": ca.vertcat(*g)},
        {
            "print_time": False,
            "ipopt": {"print_level": 0, "tol": 1e-12, "sb": "yes", "bound_relax_factor": 0.0},
        },
    )
    out = S(lbx=lbx, ubx=ubx, lbg=0, ubg=0)
    assert S.stats()["success"]
    return np.array(out["x"]).ravel()[6 * (N + 1) : 6 * (N + 1) + 3]


def test_without_active_constraints_the_first_control_is_the_lqr_law():
    P = solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    ctrl = LinearMPC(A, B, Q, R, N, dt=DT)
    x = np.array([1.0, -0.5, 0.3, 0.0, 0.2, -0.1])
    for _ in range(30):
        u = ctrl.step(x)
        assert np.max(np.abs(u + K @ x)) < 1e-9  # measured 5e-15
        x = A @ x + B @ u


def test_a_constrained_closed_loop_agrees_with_a_sparse_qp_at_every_step():
    P = solve_discrete_are(A, B, Q, R)
    ctrl = LinearMPC(
        A,
        B,
        Q,
        R,
        N,
        u_lb=-U_MAX,
        u_ub=U_MAX,
        x_lb=[-np.inf] * 3 + [-V_MAX] * 3,
        x_ub=[np.inf] * 3 + [V_MAX] * 3,
        dt=DT,
    )
    x = np.array([3.0, -1.5, 0.9, 0.0, 0.2, 0.0])
    worst, saturated, fast = 0.0, 0, 0
    for _ in range(60):
        u = ctrl.step(x)
        assert ctrl.last.success
        worst = max(worst, float(np.max(np.abs(u - sparse_qp_first_control(x, P)))))
        saturated += bool(np.any(np.abs(u) > U_MAX - 1e-9))
        x_solved, x = x, A @ x + B @ u
        fast += bool(np.any(np.abs(x[3:]) > V_MAX - 1e-6))
    assert worst < 1e-10  # measured 8e-12 (Ipopt at tol 1e-12, bounds not relaxed)
    assert saturated >= 5 and fast >= 5  # both bounds were active on the way
    Xp, Up = ctrl.plan
    assert Xp.shape == (N + 1, 6) and Up.shape == (N, 3)
    assert np.array_equal(Xp[0], x_solved)
    assert np.allclose(Xp[1:], Xp[:-1] @ A.T + Up @ B.T, atol=1e-12)


def test_an_infeasible_measured_state_falls_back_and_soft_rows_recover():
    args = dict(
        u_lb=-0.1, u_ub=0.1, x_lb=[-np.inf] * 3 + [-0.2] * 3, x_ub=[np.inf] * 3 + [0.2] * 3, dt=DT
    )
    hard = LinearMPC(A, B, Q, R, N, **args)
    x_ok = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    hard.step(x_ok)
    x_bad = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0])  # too fast to brake within one step
    u = hard.step(x_bad)
    assert not hard.last.success and hard.last.fallback and hard.last.status == "infeasible"
    assert np.all(np.abs(u) <= 0.1 + 1e-12)
    soft = LinearMPC(A, B, Q, R, N, soft=True, **args)
    u = soft.step(x_bad)
    assert soft.last.success and u[0] == pytest.approx(-0.1, abs=1e-9)  # brakes at the limit


def double_integrator_ocp(T: float = 1.0, track: float | None = None) -> OCP:
    ocp = OCP("di")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1, lb=-2, ub=2)
    ocp.dynamics(models.double_integrator(x, u))
    xr = np.array([1.0, 0.0])
    ocp.running_cost(ca.bilin(ca.DM(np.diag([4.0, 0.5])), x - xr) + 0.3 * u**2)
    ocp.terminal_cost(ca.bilin(ca.DM(np.diag([20.0, 2.0])), x - xr))
    if track is not None:
        ocp.path_constraint(x[1] + 0.5 * u, lb=-track, ub=track)
    ocp.initial_state()
    ocp.horizon(T)
    return ocp


def test_from_ocp_matches_mpc_on_the_same_ocp():
    ocp = double_integrator_ocp(track=0.6)
    lin = LinearMPC.from_ocp(ocp, DT)
    nlp = MPC(
        ocp,
        "multiple_shooting",
        N=N,
        dt=DT,
        substeps=40,
        options={"tol": 1e-12, "bound_relax_factor": 0.0},
    )
    assert lin.N == N and lin.x_ref == pytest.approx([1.0, 0.0])
    x = np.array([-0.5, 0.0])
    for _ in range(15):
        u_lin, u_nlp = lin.step(x), nlp.step(x)
        assert lin.last.success and nlp.last.success
        # RK4 with 40 substeps integrates the quartic cost exactly but for rounding; measured
        # difference 7e-13
        assert np.max(np.abs(u_lin - u_nlp)) < 1e-11
        x = lin.A @ x + lin.B @ u_lin


def test_from_ocp_refuses_what_is_not_linear_quadratic():
    with pytest.raises(ValueError, match="dynamics are not affine"):
        LinearMPC.from_ocp(get_problem("cartpole_mpc"), DT)
    ocp = OCP("nl-cost")
    x = ocp.state("x", 1)
    u = ocp.control("u", 1)
    ocp.dynamics(u)
    ocp.running_cost(x**4 + u**2)
    ocp.horizon(1.0)
    with pytest.raises(ValueError, match="running cost is not quadratic"):
        LinearMPC.from_ocp(ocp, DT)
    ocp = double_integrator_ocp()
    ocp.path_constraint(ca.sin(ocp.x[0]), ub=0.5)
    with pytest.raises(ValueError, match="path constraint row 0 is not affine"):
        LinearMPC.from_ocp(ocp, DT)
    with pytest.raises(ValueError, match="time-varying references"):
        LinearMPC.from_ocp(get_problem("car_circle"), DT)
    with pytest.raises(ValueError, match="not a whole number of dt"):
        LinearMPC.from_ocp(double_integrator_ocp(T=1.01), DT)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"R": -np.eye(3)}, ValueError, "R must be positive definite"),
        ({"N": 0}, ValueError, "N must be a positive integer"),
        ({"N": True}, TypeError, "N must be an integer"),
        ({"B": np.ones((5, 3))}, ValueError, "B must have shape"),
        ({"Q": "abc"}, TypeError, "Q must be a numeric matrix"),
        ({"u_lb": [1, 1, 1], "u_ub": [0, 0, 0]}, ValueError, r"bounds on u\[0\]: lb = 1.0 > ub"),
        ({"x_ref": [np.nan] * 6}, ValueError, "x_ref contains NaN"),
        ({"dt": -1.0}, ValueError, "dt must be a positive"),
    ],
)
def test_bad_arguments_are_named(kwargs, error, match):
    args = {"A": A, "B": B, "Q": Q, "R": R, "N": N, **kwargs}
    with pytest.raises(error, match=match):
        LinearMPC(args.pop("A"), args.pop("B"), args.pop("Q"), args.pop("R"), args.pop("N"), **args)


def test_a_bad_measurement_is_named():
    ctrl = LinearMPC(A, B, Q, R, N)
    for bad in (np.zeros(5), np.full(6, np.nan)):
        with pytest.raises(ValueError, match="measured state (must have 6 entries|contains NaN)"):
            ctrl.step(bad)


def test_the_speed_benchmark_runs_and_its_solvers_agree(capsys):
    from nmpc.benchmarks.linear_mpc import main

    assert main(["--repeat", "1"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if "directly" in line]
    assert rows and all(float(line.split()[-1]) < 1e-6 for line in rows)
