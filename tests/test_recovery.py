"""Recovery from states beyond hard state constraints, failed and capped solves (issue 12,
must-show 4)."""

import casadi as ca
import numpy as np
import pytest

from nmpc.mpc import MPC, ModelPlant, closed_loop
from nmpc.mpc.recovery import StateCheck, slot_map, soften
from nmpc.ocp import OCP
from nmpc.ocp.library import get_problem


def speed_limited_car() -> OCP:
    """P3's car on its circle (V = 1.5 m/s) with the hard speed limit v <= 2 m/s."""
    ocp = get_problem("car_circle")
    ocp.path_constraint(ocp.states[0].symbol[3], ub=2.0, name="speed")
    return ocp


def kicked_car(**options):
    """60 steps on the circle, then v = 4 m/s in the plant and 60 more steps; the controller,
    the trace after the kick and each step's info."""
    ocp = speed_limited_car()
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, **options)
    plant = ModelPlant(ocp)
    plant.reset(np.array([2.0, 0.0, np.pi / 2, 1.5]))
    before = closed_loop(ctrl, plant, steps=60, reference=ocp.meta["xr"])
    assert before.success.all()
    x = plant.state.copy()
    x[3] = 4.0
    plant.reset(x, plant.t)
    infos = []
    tr = closed_loop(
        ctrl, plant, steps=60, reference=ocp.meta["xr"], callback=lambda i, c: infos.append(c.last)
    )
    return ctrl, tr, infos


def test_a_speed_kick_recovers_on_the_soft_twin_and_returns_to_the_hard_problem():
    # max_time=None: the recovery itself, independent of the machine's load
    ctrl, tr, infos = kicked_car(max_time=None)
    v = tr.x[:-1, 3]
    recovering = np.array([i.mode == "recovery" for i in infos])
    # recovery exactly while the measured speed is beyond the limit
    np.testing.assert_array_equal(recovering, v > 2.0 + 1e-6)
    # the fastest return: full braking, v_k = 4 - 3 k dt; measured 4.4e-15 off
    k = np.arange(15)
    np.testing.assert_allclose(tr.x[k, 3], 4.0 - 3.0 * 0.05 * k, rtol=0, atol=1e-9)
    assert recovering.sum() == 14  # 4 - 0.15 k <= 2 first at k = 14
    assert np.all(tr.x[14:, 3] <= 2.0 + 1e-6)  # within the limit after it
    # no step replays a stale plan; every step's solve converged
    assert not tr.fallback.any() and tr.success.all()
    # tracking again within 30 steps of the kick, the error falling from there: measured
    # 0.14 m at step 30 (from 0.84 m ahead of the reference after braking), 2.0e-3 m at 60
    err = np.linalg.norm(tr.x[:, :2] - tr.ref[:, :2], axis=1)
    assert err[30] < 0.2 and np.max(err[30:]) == err[30] and err[60] < 3e-3
    s = tr.summary()
    assert s["recovery_steps"] == 14 and s["fallback_steps"] == 0


def violation(nlp, w, p) -> float:
    """max(0, lbg - g, g - ubg, lbw - w, w - ubw), written out again for the test."""
    g = np.array(ca.Function("g", [nlp.w, nlp.p], [nlp.g])(w, p)).ravel()
    return max(
        0.0,
        np.max(nlp.lbg - g),
        np.max(g - nlp.ubg),
        np.max(nlp.lbw - w),
        np.max(w - nlp.ubw),
    )


def test_without_recovery_a_failed_solve_replaces_a_worse_stale_plan(monkeypatch):
    """The hard problem alone is infeasible for the 14 steps after the kick; each failed
    iterate replaces the plan exactly when it violates the constraints at the measured state
    no more than the shifted plan, so the car still brakes instead of holding v = 4."""
    ocp = speed_limited_car()
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, max_time=None, recovery=False)
    checks = []
    step = ctrl.step

    def watched(x, t=0.0, params=None):
        old = None if ctrl._accepted is None else ctrl._shifted_plan(x)
        u = step(x, t, params)
        res = ctrl.last.result
        if not res.success and old is not None:
            p = res.p
            checks.append(
                (ctrl.last.fallback, violation(ctrl.nlp, res.w, p), violation(ctrl.nlp, old, p))
            )
        return u

    monkeypatch.setattr(ctrl, "step", watched)
    plant = ModelPlant(ocp)
    plant.reset(np.array([2.0, 0.0, np.pi / 2, 1.5]))
    closed_loop(ctrl, plant, steps=2)  # a plan to fall back on
    x = plant.state.copy()
    x[3] = 4.0
    plant.reset(x, plant.t)
    tr = closed_loop(ctrl, plant, steps=30)
    assert len(checks) >= 10  # measured 13 failed steps
    for fallback, new, old in checks:
        assert fallback == (new > old)
    # braking on the failed iterates: back within the limit (measured at step 14)
    assert np.all(tr.x[14:, 3] <= 2.0 + 1e-6)


@pytest.mark.parametrize("max_iter", [1, 3])
def test_a_capped_controller_converges_on_the_car(max_iter):
    """From rest 2 m off the circle, with max_iter iterations per step: each capped iterate
    warm-starts the next step (a real-time iteration), so within 20 steps the applied control
    is the converged one from the same state (a cold solve to tol 1e-10)."""
    ocp = get_problem("car_circle")
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, max_iter=max_iter, max_time=None)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    tr = closed_loop(ctrl, plant, steps=30)
    assert tr.capped.any() and not tr.fallback.any()
    assert all(s in ("Maximum_Iterations_Exceeded", "Solve_Succeeded") for s in tr.status)
    assert np.array_equal(tr.capped, np.array(tr.status) == "Maximum_Iterations_Exceeded")
    ref = MPC(ocp, "multiple_shooting", N=20, dt=0.05, max_time=None, options={"tol": 1e-10})
    du = []
    for k in range(20, 30):
        ref.reset()
        du.append(np.max(np.abs(ref.step(tr.x[k], tr.t[k]) - tr.u[k])))
    # measured at most 1e-4 (max_iter = 1, from step 12) and 0 (max_iter = 3, from step 3)
    assert max(du) < 1e-3


@pytest.mark.parametrize("max_iter", [1, 3])
def test_a_capped_controller_keeps_the_cart_pole_on_its_track(max_iter):
    ocp = get_problem("cartpole_mpc", track=1.0)
    ctrl = MPC(ocp, "multiple_shooting", N=40, dt=0.05, max_iter=max_iter, max_time=None)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    tr = closed_loop(ctrl, plant, steps=150)
    assert tr.capped.sum() > 5 and not tr.fallback.any()
    # on the 1 m track: measured max |p| 0.54 (max_iter = 1), 0.84 (3); swung up and at rest
    assert np.max(np.abs(tr.x[:, 0])) <= 1.0
    assert np.all(np.cos(tr.x[-20:, 1]) < -0.9999) and np.all(np.abs(tr.x[-20:, 2:]) < 0.01)


def speed_limited_integrator(bound: str) -> OCP:
    """x'' = u, |u| <= 2, the speed limit |x'| <= 1 as a state bound ('bound'), a hard path
    constraint ('hard') or a soft one with weight 1e4 ('soft')."""
    ocp = OCP("speed_limit")
    if bound == "bound":
        x = ocp.state("x", 2, lb=[-np.inf, -1.0], ub=[np.inf, 1.0])
    else:
        x = ocp.state("x", 2)
        ocp.path_constraint(x[1], lb=-1.0, ub=1.0, soft=bound == "soft", weight=1e4)
    u = ocp.control("u", 1, lb=-2, ub=2)
    ocp.dynamics(ca.vertcat(x[1], u))
    ocp.running_cost((x[0] - 1) ** 2 + 0.1 * u**2)
    ocp.initial_state()
    ocp.horizon(2.0)
    return ocp


@pytest.mark.parametrize("bound", ["bound", "hard"])
def test_recovery_is_the_closed_loop_of_the_soft_problem(bound):
    """From the speed 1.6 beyond the limit 1: the controller of the hard problem (a state
    bound or a hard path constraint) recovers on its twin exactly as the controller of the
    problem stated soft by hand with the same weight (a second formulation)."""
    x0 = np.array([0.0, 1.6])
    trs = []
    for b in (bound, "soft"):
        ocp = speed_limited_integrator(b)
        ctrl = MPC(ocp, "multiple_shooting", N=20, max_time=None, options={"tol": 1e-10})
        plant = ModelPlant(ocp)
        plant.reset(x0)
        trs.append(closed_loop(ctrl, plant, steps=30))
    tr, soft = trs
    assert tr.success.all() and tr.recovery.sum() == 3  # 1.6 - 0.2 k <= 1 first at k = 3
    assert not soft.recovery.any()
    # measured 9.1e-8 apart in the controls (Ipopt at tol 1e-10)
    np.testing.assert_allclose(tr.u, soft.u, rtol=0, atol=1e-6)


def test_the_soft_twin_has_the_solution_of_a_feasible_problem():
    """Exact penalty: from a state within the limit the twin's optimum is the problem's."""
    hard = speed_limited_integrator("bound").compile()
    twin = soften(hard, 1e4)
    assert np.all(np.isinf(twin.x_lb)) and twin.h_soft.all() and twin.h_weight[0] == 1e4
    x0 = np.array([-2.0, 0.5])  # 3 m to go in 2 s: at the limit
    plans = []
    for prob in (hard, twin):
        ctrl = MPC(prob, "multiple_shooting", N=20, max_time=None, options={"tol": 1e-10})
        ctrl.step(x0)
        assert ctrl.last.success and ctrl.last.mode == "nominal"
        plans.append(ctrl.plan)
    (_, xa, ua), (_, xb, ub) = plans
    assert np.max(np.abs(xa[:, 1])) == pytest.approx(1.0, abs=1e-8)  # the limit is active
    # measured 2.3e-6 in the controls (the slacks' barrier at tol 1e-10)
    np.testing.assert_allclose(ub, ua, rtol=0, atol=1e-5)


def test_state_check_and_slot_map():
    prob = speed_limited_integrator("hard").compile()
    check = StateCheck(prob)
    p = np.zeros(0)
    assert check(np.array([0.0, 0.5]), p, 0.0) == 0.0
    assert check(np.array([0.0, 1.6]), p, 0.0) == pytest.approx(0.6, rel=1e-14)
    assert check(np.array([0.0, -1.25]), p, 0.0) == pytest.approx(0.25, rel=1e-14)
    bounded = StateCheck(speed_limited_integrator("bound").compile())
    assert bounded(np.array([3.0, -1.5]), p, 0.0) == pytest.approx(0.5, rel=1e-14)
    ctrl = MPC(prob, "multiple_shooting", N=5, recovery="eager")
    ia, ib = ctrl._to_twin
    names_a = [str(ctrl.nlp.w[i]) for i in ia]
    names_b = [str(ctrl._twin.nlp.w[i]) for i in ib]
    assert names_a == names_b and len(ia) == ctrl.nlp.nw  # the hard problem has no slacks
    assert ctrl._twin.nlp.nw == ctrl.nlp.nw + 5  # a slack per node but the first (x0 given)
    with pytest.raises(RuntimeError, match="do not match"):
        slot_map(ctrl.nlp, MPC(prob, "multiple_shooting", N=4).nlp)


def test_bad_recovery_options():
    ocp = speed_limited_integrator("hard")
    with pytest.raises(ValueError, match="recovery must be"):
        MPC(ocp, "multiple_shooting", N=5, recovery="later")
    with pytest.raises(TypeError, match="recovery must be True or False"):
        MPC(ocp, "multiple_shooting", N=5, recovery=1)
    with pytest.raises(ValueError, match="recovery_weight"):
        MPC(ocp, "multiple_shooting", N=5, recovery_weight=-1.0)
    with pytest.raises(ValueError, match="recovery_weight"):
        soften(ocp.compile(), np.inf)


def test_a_solver_that_cannot_take_the_twin_turns_recovery_off_and_the_loop_runs_on():
    """HPIPM (in the SQP method) needs the stage structure the twin's slacks break: the first
    recovery step warns, turns recovery off and solves the OCP itself."""
    ocp = speed_limited_car()
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="sqp:qpsol=hpipm", max_time=None)
    plant = ModelPlant(ocp)
    plant.reset(np.array([2.0, 0.0, np.pi / 2, 4.0]))
    with pytest.warns(RuntimeWarning, match="recovery turned off: sqp cannot take"):
        tr = closed_loop(ctrl, plant, steps=3)
    assert not tr.recovery.any() and np.all(np.isfinite(tr.u))
    with pytest.raises(ValueError, match="sqp cannot take"):  # a LayoutError, at once
        MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="sqp:qpsol=hpipm", recovery="eager")


def test_rti_recovers_through_prepare_and_feedback():
    """The speed kick with the real-time iteration (HPIPM, whose stage structure the twin's
    slacks do not fit: the twin's QP is condensed) driven by prepare(t) / feedback(x): the
    same 14 full-braking recovery steps as the converged controller (measured), then the
    hard problem again."""
    ocp = speed_limited_car()
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="rti:iterations=2")
    plant = ModelPlant(ocp)
    plant.reset(np.array([2.0, 0.0, np.pi / 2, 1.5]))
    modes, v = [], []
    for k in range(100):
        if k == 60:
            x = plant.state.copy()
            x[3] = 4.0
            plant.reset(x, plant.t)
        ctrl.prepare(plant.t)
        u = ctrl.feedback(plant.state)
        modes.append(ctrl.last.mode)
        v.append(plant.state[3])
        plant.apply(u, 0.05)
    recovering = np.array(modes) == "recovery"
    assert recovering.sum() == 14 and recovering[60:74].all()
    np.testing.assert_allclose(v[60:75], 4.0 - 0.15 * np.arange(15), atol=1e-6)
    assert max(v[74:]) <= 2.0 + 1e-6 and modes[-1] == "nominal"
