"""Receding-horizon control (issue 3) against independent references."""

import casadi as ca
import numpy as np
import pytest

from nmpc.mpc import MPC, ModelPlant, closed_loop
from nmpc.mpc.ilqr import ILQR
from nmpc.mpc.lqr import discrete_lqr, discretize
from nmpc.ocp import OCP, models
from nmpc.ocp.library import get_problem
from nmpc.transcription import solve

LQ = get_problem("linear_quadratic").meta


def lq_ocp(N: int, dt: float) -> OCP:
    ocp = OCP("lq")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1)
    ocp.dynamics(models.linear(x, u, LQ["A"], LQ["B"]))
    ocp.running_cost(ca.bilin(ca.DM(LQ["Q"]), x, x) + ca.bilin(ca.DM(LQ["R"]), u, u))
    ocp.initial_state()
    ocp.horizon(N * dt)
    return ocp


# Backends that represent the sampled-data LQ problem exactly: held controls with an
# accurate integrator (RK4 with 20 substeps: 1e-11), or collocation (Gauss/Radau of degree
# 3-5 integrate the linear flow to ~1e-10). Polynomial controls of order >= 1 are a
# different, richer control family, so their first control is not the LQR law.
EXACT = [
    ("multiple_shooting", {"substeps": 20}),
    ("single_shooting", {"substeps": 20}),
    ("piecewise_constant", {"segments": 10, "substeps": 20}),
    ("polynomial", {"order": 0, "segments": 10, "substeps": 20, "shooting": "multiple"}),
    ("collocation", {"degree": 3}),
    ("collocation", {"degree": 5, "scheme": "radau"}),
]


@pytest.mark.parametrize("backend", EXACT, ids=lambda b: b[0] + str(b[1].get("degree", "")))
def test_unconstrained_mpc_with_lqr_terminal_cost_is_the_lqr_law(backend):
    dt, N = 0.1, 10
    # reference: scipy's DARE on the exact zero-order-hold discretisation (expm)
    K, _ = discrete_lqr(*discretize(LQ["A"], LQ["B"], LQ["Q"], LQ["R"], dt))
    ctrl = MPC(
        lq_ocp(N, dt),
        backend[0],
        N=N,
        dt=dt,
        terminal_cost="lqr",
        target=(np.zeros(2), np.zeros(1)),
        **backend[1],
    )
    for x0 in ([1.0, -0.5], [-0.3, 2.0]):
        u = ctrl.step(np.array(x0), 0.0)
        # against expm: measured 7.0e-10 (Legendre-3), 3.8e-11 (RK4, 20 substeps); 10x
        np.testing.assert_allclose(u, -K @ np.array(x0), rtol=0, atol=7e-9)


def test_without_terminal_cost_a_short_horizon_is_not_lqr():
    dt, N = 0.1, 3
    K, _ = discrete_lqr(*discretize(LQ["A"], LQ["B"], LQ["Q"], LQ["R"], dt))
    u = MPC(lq_ocp(N, dt), "multiple_shooting", N=N, dt=dt).step(np.array([1.0, -0.5]))
    assert abs(u[0] - (-K @ [1.0, -0.5])[0]) > 1e-3


CARTPOLE = [
    ("multiple_shooting", {}),
    ("single_shooting", {}),
    ("collocation", {"degree": 3, "scheme": "radau"}),
    ("piecewise_constant", {"segments": 40}),
    ("polynomial", {"order": 2, "segments": 10, "shooting": "multiple"}),
]


@pytest.mark.parametrize("backend", CARTPOLE, ids=lambda b: b[0])
def test_cartpole_swing_up_closed_loop(backend):
    ocp = get_problem("cartpole_mpc", u_max=20.0, track=1.0)
    # max_time=None: a reference test of the converged closed loop (under the default
    # deadline, single shooting's solves of about 45 ms are capped when the machine is busy)
    ctrl = MPC(ocp, backend[0], N=40, dt=0.05, max_time=None, **backend[1])
    plant = ModelPlant(ocp)  # CVODES at 1e-10, not the controller's RK4
    plant.reset(np.zeros(4))
    trace = closed_loop(ctrl, plant, steps=110)
    th = trace.x[:, 1]
    # upright (cos th = -1, any winding) and at rest over the last second: measured 1 + cos
    # th at most 5.0e-7 and rates at most 0.014 (single shooting and piecewise constant)
    assert np.all(np.cos(th[-20:]) < -0.999995), np.cos(th[-20:])
    assert np.all(np.abs(trace.x[-20:, 2:]) < 0.03)
    assert np.all(np.abs(trace.u) <= 20.0 + 1e-9)
    # the soft track limit is an exact penalty: the plant (CVODES) departs from the RK4
    # prediction and the plan from a state beyond the limit: measured 1.4e-5 (multiple
    # shooting), 2.5e-7 (collocation), inside the limit otherwise
    assert np.max(np.abs(trace.x[:, 0])) <= 1.0 + 5e-5
    assert np.all(np.abs(trace.plans[:, 1:, 0]) <= 1.0 + 5e-5)
    assert trace.fallback.sum() <= 2  # measured 2 (single shooting), 0 for the others


def test_warm_start_halves_the_median_iterations():
    ocp = get_problem("car_circle")
    medians = {}
    for warm in (False, True):
        # max_time=None: iteration counts of converged solves, whatever the machine's load
        ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, warm_start=warm, max_time=None)
        plant = ModelPlant(ocp, integrator="rk4", substeps=10)
        plant.reset(np.zeros(4))
        trace = closed_loop(ctrl, plant, steps=100)
        assert trace.success.all()
        medians[warm] = float(np.median(trace.iterations))
    print(f"median Ipopt iterations per step: cold {medians[False]}, warm {medians[True]}")
    assert medians[True] * 2 <= medians[False]


def problems_closed_loop(name: str, steps: int):
    """benchmarks/PROBLEMS.md's closed loop of P2 or P3: multiple shooting, N = 20, dt = 0.05,
    the plant RK4 with 10 substeps from rest at the origin; the trace (with the reference)
    and J_cl = sum_i (x_i - xr_i)' Q (x_i - xr_i) + (u_i - ur)' R (u_i - ur)."""
    ocp = get_problem(name)
    m = ocp.meta
    ref = m.get("xr", lambda t: np.tile(m["xref"], (len(t), 1)))
    # max_time=None: the reference has no wall-time cap (a cap hit on a busy machine would
    # change the iterates)
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, max_time=None)
    plant = ModelPlant(ocp, integrator="rk4", substeps=10)
    plant.reset(np.zeros(ref(np.zeros(1)).shape[1]))
    tr = closed_loop(ctrl, plant, steps=steps, reference=ref)
    dx, du = tr.x[:-1] - tr.ref[:-1], tr.u - m.get("ur", m.get("uref"))
    J = np.einsum("ki,ij,kj->", dx, m["Q"], dx) + np.einsum("ki,ij,kj->", du, m["R"], du)
    return tr, m, J


def test_p3_closed_loop_cost_matches_the_reference():
    # benchmarks/PROBLEMS.md P3: J_cl = 607.876 from plain CasADi + Ipopt
    tr, m, J = problems_closed_loop("car_circle", 200)
    assert J == pytest.approx(607.876, abs=1e-3)  # measured 8.8e-5 off: the reference's rounding
    # benchmarks/PROBLEMS.md's check asks 0.1 m and 0.05 m; measured 1.2e-6 m, 4.1e-7 m; 10x
    late = tr.t >= 5.0
    assert np.max(np.linalg.norm(tr.x[late, :2] - tr.ref[late, :2], axis=1)) < 1.2e-5
    assert np.max(np.abs(np.linalg.norm(tr.x[late, :2], axis=1) - 2.0)) < 4e-6


def test_the_nlp_and_solver_are_built_once(monkeypatch):
    built = []
    real = ca.nlpsol
    monkeypatch.setattr(ca, "nlpsol", lambda *a, **k: built.append(a[0]) or real(*a, **k))
    ocp = get_problem("car_circle")
    ctrl = MPC(ocp, "collocation", N=10, dt=0.05)
    at_build = list(built)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    closed_loop(ctrl, plant, steps=15)
    assert built == at_build  # nothing is built per step
    # one instance per option set: the cold first solve, the warm-start options after it
    assert [n for n in at_build if n.startswith("ipopt_")] == ["ipopt_cold", "ipopt_warm"]


def test_reference_window_is_sampled_on_the_backend_grid():
    ocp = get_problem("car_circle")
    xr = ocp.meta["xr"]
    ctrl = MPC(ocp, "collocation", N=10, dt=0.05, degree=2, scheme="radau")
    t = 1.3
    ctrl.step(xr(t) + np.array([0.05, -0.05, 0.02, 0.0]), t)
    p = ctrl.parameters(np.zeros(4), t)
    taus = ctrl.nlp.reference_taus
    # nodes (stage cost), Radau points and the terminal node, in horizon time
    c = np.array(ca.collocation_points(2, "radau"))
    points = np.r_[np.arange(10) / 10, ((np.arange(10)[:, None] + c) / 10).ravel(), 1.0]
    expected = np.unique(np.round(points, 12))
    np.testing.assert_allclose(taus, expected, atol=1e-12)
    samples = p[ctrl.nlp.param_slices["r"]].reshape(len(taus), 4)
    np.testing.assert_allclose(samples, xr(t + 0.5 * taus))
    # the plan tracks the moving reference: its end 0.045 m off, from 0.071 m at the start
    assert np.linalg.norm(ctrl.plan[1][-1, :2] - xr(t + 0.5)[:2]) < 0.7 * np.hypot(0.05, 0.05)


def flaky_solver(monkeypatch, ctrl, corrupt: bool) -> None:
    """Make every third solve of 'ctrl' report failure; 'corrupt' also makes its iterate NaN
    (a solve that returned nothing usable)."""
    real = ctrl.solver.solve
    calls = {"n": 0}

    def flaky(*a, **k):
        calls["n"] += 1
        res = real(*a, **k)
        if calls["n"] % 3 == 0:
            res.success, res.status = False, "Forced_Failure"
            res.outcome = "error"
            if corrupt:
                res.w = np.full(ctrl.nlp.nw, np.nan)
        return res

    monkeypatch.setattr(ctrl.solver, "solve", flaky)


def test_forced_failures_apply_the_shifted_plan_and_the_loop_runs_on(monkeypatch):
    ocp = get_problem("car_circle")
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, max_time=None)
    flaky_solver(monkeypatch, ctrl, corrupt=True)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    plans = []
    tr = closed_loop(ctrl, plant, steps=30, callback=lambda i, _: plans.append(ctrl.plan))
    assert tr.fallback.sum() == 10 and tr.steps == 30
    for i in np.flatnonzero(tr.fallback):
        # the applied control is the next control of the previous accepted plan
        np.testing.assert_allclose(
            tr.u[i], np.clip(plans[i - 1][2][1], ocp.compile().u_lb, ocp.compile().u_ub)
        )
    # on the circle despite every third solve failing: measured 0.039 off after 30 steps
    assert np.linalg.norm(tr.x[-1, :2]) == pytest.approx(2.0, abs=0.1)


def test_a_failed_solve_no_worse_than_the_shifted_plan_replaces_it(monkeypatch):
    """The forced failures return the converged iterate: its constraint violation (1e-9 or
    so) is below the shifted plan's (whose first interval misses the measured state), so it
    replaces the plan and its first control is applied: the loop is the unforced one."""
    ocp = get_problem("car_circle")
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, max_time=None)
    flaky_solver(monkeypatch, ctrl, corrupt=False)
    ref = MPC(ocp, "multiple_shooting", N=20, dt=0.05, max_time=None)
    trs = []
    for c in (ctrl, ref):
        plant = ModelPlant(ocp)
        plant.reset(np.zeros(4))
        trs.append(closed_loop(c, plant, steps=30))
    tr, base = trs
    assert (~tr.success).sum() == 10 and not tr.fallback.any()
    # the same controls as the unforced loop: measured 0 (the same iterates)
    np.testing.assert_allclose(tr.u, base.u, rtol=0, atol=1e-12)
    res = ctrl.last.result  # the 30th solve, a forced failure: its iterate at its state
    assert not res.success and ctrl.violation(res.w, res.p) < 1e-6  # measured 8e-14
    # its plan shifted to the next measured state, as the next step would compare it
    shifted = ctrl._shifted_plan(tr.x[-1])
    # the held last interval misses the dynamics by v dt: measured 0.071
    assert ctrl.violation(shifted, ctrl.parameters(tr.x[-1], tr.t[-1])) > 0.05


def test_iteration_cap_counts_as_failure_and_the_loop_runs_on():
    ocp = get_problem("cartpole_mpc")
    ctrl = MPC(ocp, "multiple_shooting", N=40, dt=0.05, max_iter=3)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    tr = closed_loop(ctrl, plant, steps=20)
    assert tr.steps == 20 and (~tr.success).any()
    assert all(
        s in ("Maximum_Iterations_Exceeded", "Solve_Succeeded", "Solved_To_Acceptable_Level")
        for s in tr.status
    )
    assert np.all(np.isfinite(tr.u))


def soft_bound_ocp(soft: bool) -> OCP:
    ocp = OCP("speed_limit")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1, lb=-2, ub=2)
    ocp.dynamics(ca.vertcat(x[1], u))
    ocp.running_cost((x[0] - 1) ** 2 + 0.1 * u**2)
    ocp.path_constraint(x[1], lb=-1.0, ub=1.0, soft=soft, weight=1e3)
    ocp.initial_state()
    ocp.horizon(2.0)
    return ocp


def test_soft_constraints_recover_from_a_violating_state():
    x0 = np.array([0.0, 1.6])  # the speed limit is 1: violated at the start
    hard = MPC(soft_bound_ocp(False), "multiple_shooting", N=20, recovery=False)
    hard.step(x0)
    assert not hard.last.success  # infeasible: x1 cannot be within the limit in 0.1 s
    ctrl = MPC(soft_bound_ocp(True), "multiple_shooting", N=20, max_time=None)
    plant = ModelPlant(soft_bound_ocp(True))
    plant.reset(x0)
    tr = closed_loop(ctrl, plant, steps=40)
    assert tr.success.all()
    inside = np.flatnonzero(np.abs(tr.x[:, 1]) <= 1.0 + 1e-6)
    assert inside[0] <= 4  # back within the limit after braking at full force
    assert np.all(np.abs(tr.x[inside[0] :, 1]) <= 1.0 + 1e-9)  # at the limit: measured 8.9e-16
    assert abs(tr.x[-1, 0] - 1.0) < 5e-3  # measured 1.2e-3 (still settling after 2 s)


def test_terminal_set_constraint():
    dt, N = 0.1, 5
    ctrl = MPC(
        lq_ocp(N, dt),
        "multiple_shooting",
        N=N,
        dt=dt,
        terminal_cost="lqr",
        target=(np.zeros(2), np.zeros(1)),
        terminal_set=0.01,
    )
    ctrl.step(np.array([1.0, -0.5]))
    xN = ctrl.plan[1][-1]
    assert xN @ ctrl.P @ xN <= 0.01 + 1e-7  # active, to Ipopt's tolerance: measured 1.0e-8
    free = MPC(
        lq_ocp(N, dt),
        "multiple_shooting",
        N=N,
        dt=dt,
        terminal_cost="lqr",
        target=(np.zeros(2), np.zeros(1)),
    )
    free.step(np.array([1.0, -0.5]))
    assert free.plan[1][-1] @ free.P @ free.plan[1][-1] > 0.01


def test_ilqr_and_nlp_mpc_reach_the_same_cost():
    ocp = get_problem("car_circle")
    x0 = np.array([2.1, -0.1, np.pi / 2 + 0.1, 1.2])
    res = ILQR(ocp, N=20, dt=0.05).plan(x0)
    sol = solve(ocp, "multiple_shooting", N=20, x0=x0, options={"tol": 1e-12})
    assert res.converged and sol.success
    # the same discrete problem: measured 2.1e-11 relative in cost, 2.5e-6 in the controls
    # (iLQR's stop at a relative decrease of 1e-8); 10x. At tol=1e-3 they are 1.2e-6, 5.2e-4.
    assert res.cost == pytest.approx(sol.objective, rel=2e-10)
    np.testing.assert_allclose(res.u, sol.u, rtol=0, atol=2.5e-5)


def test_ilqr_and_multiple_shooting_agree_on_a_time_varying_problem_from_t0():
    """Time in the dynamics and a reference in the running and terminal costs, from t0 = 1.3:
    iLQR's RK4 stages must sample both where multiple shooting does."""
    from test_transcriptions import TV, tv_tracking_ocp

    res = ILQR(tv_tracking_ocp(), N=50, dt=0.04).plan(TV["x0"], t0=TV["t0"])
    sol = solve(tv_tracking_ocp(), "multiple_shooting", N=50, t0=TV["t0"], options={"tol": 1e-12})
    assert res.converged and sol.success
    # LQ: iLQR converges in two iterations; measured 6.4e-16 in cost, 1.0e-8 in the controls
    assert res.cost == pytest.approx(sol.objective, rel=1e-12)
    np.testing.assert_allclose(res.u, sol.u, rtol=0, atol=1e-7)


def test_p2_closed_loop_cost_matches_the_reference():
    # benchmarks/PROBLEMS.md P2: J_cl = 373.994 (rounded to 1e-3) from plain CasADi + Ipopt,
    # within 5 cm from t = 1.40 s, max tilt 0.43 rad
    tr, m, J = problems_closed_loop("quadrotor_hover", 100)
    assert tr.success.all()
    assert J == pytest.approx(373.994, abs=1e-3)  # measured 373.99436: the rounding
    err = np.linalg.norm(tr.x[:, :3] - m["xref"][:3], axis=1)
    assert tr.t[np.flatnonzero(err >= 0.05)[-1] + 1] == pytest.approx(1.40)
    assert np.max(np.abs(tr.x[:, 6:8])) == pytest.approx(0.43, abs=5e-3)  # measured 0.4343
    # the check: final position and speed within 0.02 (measured 2.6e-5 m, 7.1e-5 m/s)
    assert err[-1] < 2e-4 and np.linalg.norm(tr.x[-1, 3:6]) < 7e-4
    assert np.all((tr.u >= 0.0) & (tr.u <= 0.15))


def test_ilqr_in_the_loop_with_box_constrained_controls():
    ocp = get_problem("quadrotor_hover")
    m = ocp.meta
    ctrl = ILQR(ocp, N=20, dt=0.05)
    plant = ModelPlant(ocp, integrator="rk4", substeps=10)
    plant.reset(np.zeros(12))
    tr = closed_loop(ctrl, plant, steps=60)
    assert np.all((tr.u >= -1e-12) & (tr.u <= 0.15 + 1e-12))
    assert np.linalg.norm(tr.x[-1, :3] - m["xref"][:3]) < 5e-3  # measured 2.0e-3 (settling)


def test_bad_input_to_the_controller():
    with pytest.raises(ValueError, match="initial state is a parameter"):
        MPC(get_problem("cartpole_swingup"), "multiple_shooting")
    ctrl = MPC(get_problem("car_circle"), "multiple_shooting", N=5, dt=0.05)
    with pytest.raises(ValueError, match="measured state contains NaN"):
        ctrl.step(np.array([0, np.nan, 0, 0]))
    with pytest.raises(ValueError, match="measured state must have 4 entries"):
        ctrl.step(np.zeros(3))
    with pytest.raises(ValueError, match="target"):
        MPC(get_problem("car_circle"), "multiple_shooting", N=5, terminal_cost="lqr")
    with pytest.raises(ValueError, match="path or final constraints"):
        ILQR(get_problem("cartpole_mpc"))


def test_wall_time_cap_applies_the_iterate_without_stopping_the_loop():
    ocp = get_problem("cartpole_mpc")
    ctrl = MPC(ocp, "single_shooting", N=40, dt=0.05, max_time=1e-3)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    tr = closed_loop(ctrl, plant, steps=5)
    assert tr.steps == 5 and tr.capped.all() and not tr.fallback.any()
    assert set(tr.status) == {"Maximum_WallTime_Exceeded"}
    assert np.all(np.isfinite(tr.u)) and np.all(np.abs(tr.u) <= 20)


def test_a_steps_plan_keeps_its_own_parameters_after_the_next_step():
    """The plan of a step read after later steps (a lazy result whose p buffer the next
    step overwrites) still starts at its own time and state."""
    ocp = get_problem("car_circle")
    ctrl = MPC(ocp, "multiple_shooting", N=10, dt=0.05)
    x0 = np.array([2.0, 0.0, np.pi / 2, 1.5])
    ctrl.step(x0, 0.0)
    first = ctrl.last
    ctrl.step(x0 + 0.01, 0.05)
    assert first.plan_t[0] == 0.0
    np.testing.assert_allclose(first.plan_x[0], x0, atol=1e-12)
