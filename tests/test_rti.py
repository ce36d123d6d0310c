"""Real-time iteration: SQP steps against Ipopt at convergence, the split step, the fallback."""

from __future__ import annotations

import numpy as np
import pytest

from nmpc.mpc import MPC, ModelPlant, closed_loop
from nmpc.ocp.library import get_problem
from nmpc.transcription import LayoutError, solve

P1_COST = 53.6638  # benchmarks/PROBLEMS.md, multiple shooting, N = 50


def p1_parametric():
    """P1 with its initial state a parameter, so that MPC takes it."""
    ocp = get_problem("cartpole_swingup")
    ocp.initial_state()
    return ocp


def test_rti_iterations_reach_ipopt_on_p1_first_mpc_step():
    """Full-step SQP with the Gauss-Newton Hessian (here the objective's, h u^2) converges
    only linearly from the cold guess: 100 steps reach Ipopt's solution (measured: cost
    equal to 4e-10, first control to 2e-8)."""
    x0 = np.zeros(4)
    ref = MPC(p1_parametric(), "multiple_shooting", N=50)
    u_ref = ref.step(x0)
    rti = MPC(p1_parametric(), "multiple_shooting", N=50, solver="rti:iterations=100")
    u = rti.step(x0)
    assert ref.last.cost == pytest.approx(P1_COST, abs=1e-4)
    assert rti.last.success and rti.last.iterations == 100
    assert rti.last.cost == pytest.approx(ref.last.cost, rel=1e-8)
    assert u == pytest.approx(u_ref, abs=1e-6)
    plan = rti.last.plan_x
    assert plan[-1] == pytest.approx([0.0, np.pi, 0.0, 0.0], abs=1e-8)


@pytest.mark.parametrize(("hessian", "iterations"), [("gauss_newton", 100), ("exact", 60)])
def test_hessians_converge_to_ipopt_and_converged_sqp(hessian, iterations):
    """Both Hessians converge on P1 (open loop); the exact one, regularised by eigenvalue
    clipping, in fewer steps (measured: 60 steps to a cost error 1e-9, a violation 2e-10;
    Gauss-Newton 100 steps to 1e-10; full steps from the cold guess, no globalisation)."""
    ocp = get_problem("cartpole_swingup")
    ipopt = solve(ocp, "multiple_shooting", N=50)
    sqp = solve(ocp, "multiple_shooting", N=50, solver="sqp:qpsol=hpipm")
    spec = f"rti:iterations={iterations},hessian={hessian!r}"
    rti = solve(ocp, "multiple_shooting", N=50, solver=spec)
    assert rti.success and sqp.success
    assert rti.objective == pytest.approx(ipopt.objective, rel=1e-7)
    assert rti.objective == pytest.approx(sqp.objective, rel=1e-7)
    assert rti.constraint_violation < 1e-7
    assert np.max(np.abs(rti.u - ipopt.u)) < 1e-3 * 20.0  # u is up to 20 N


def test_first_controls_of_a_p2_loop_agree_with_ipopt():
    """P2 quadrotor, 8 closed-loop steps: RTI with 10 steps per sample gives Ipopt's controls
    (measured max difference 3e-8 N), one step per sample stays within 6e-3 N of them."""
    ocp = get_problem("quadrotor_hover")
    ctrls = {
        spec: MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver=spec)
        for spec in ("ipopt", "rti:iterations=10", "rti")
    }
    controls = {}
    for spec, ctrl in ctrls.items():
        plant = ModelPlant(ocp, integrator="rk4", substeps=10)
        plant.reset(ocp.meta["x0"])
        tr = closed_loop(ctrl, plant, steps=8)
        assert tr.success.all() and not tr.fallback.any()
        controls[spec] = tr.u
    assert np.max(np.abs(controls["rti:iterations=10"] - controls["ipopt"])) < 1e-6
    assert np.max(np.abs(controls["rti"] - controls["ipopt"])) < 1e-2


def test_condensed_qp_steps_like_the_sparse_qp():
    """The same RTI loop on P3 (30 steps) with the QP condensed to the controls and solved by
    daqp, and with OSQP (tolerances 1e-9) on the whole sparse QP: the same controls (measured
    max difference 4e-9; HPIPM's looser tolerance of 1e-6 moves them by up to 5e-3)."""
    ocp = get_problem("car_circle")
    controls = []
    for qp in ("osqp", "condensed"):
        ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver=f"rti:qp={qp!r}")
        plant = ModelPlant(ocp, integrator="rk4", substeps=10)
        plant.reset(ocp.meta["x0"])
        tr = closed_loop(ctrl, plant, steps=30)
        assert tr.success.all() and not tr.fallback.any()
        controls.append(tr.u)
    assert np.max(np.abs(controls[0] - controls[1])) < 1e-6


def test_collocation_with_the_condensed_qp_reaches_ipopt():
    """Legendre collocation on P3: the collocation states are eliminated with the node
    states; 10 steps per sample give the controls of Ipopt on the same NLP over 10 closed-loop
    steps (measured max difference 6e-15), no step falls back."""
    ocp = get_problem("car_circle")
    controls = []
    for spec in ("ipopt", "rti:iterations=10,qp='condensed'"):
        ctrl = MPC(ocp, "collocation", N=20, dt=0.05, solver=spec)
        plant = ModelPlant(ocp, integrator="rk4", substeps=10)
        plant.reset(ocp.meta["x0"])
        tr = closed_loop(ctrl, plant, steps=10)
        assert tr.success.all() and not tr.fallback.any()
        controls.append(tr.u)
    assert np.max(np.abs(controls[0] - controls[1])) < 1e-8


def test_split_step_tracks_like_the_fused_one_and_reports_its_latency():
    """prepare(t) linearises at the shifted plan with its predicted state, feedback(x) only
    writes the measured x0 into the QP: on P3 (RK4 plant with 10 substeps) its controls
    stay within 2e-2 of the fused step's, which linearises at the measured state (measured
    max difference 5.5e-3 over 15 steps), and the feedback latency is part of the step."""
    ocp = get_problem("car_circle")
    fused = MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="rti")
    split = MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="rti")
    plant = ModelPlant(ocp, integrator="rk4", substeps=10)
    plant.reset(ocp.meta["x0"])
    x, t, diff = plant.state, 0.0, []
    for i in range(15):
        u = fused.step(x, t)
        split.prepare(t)
        diff.append(np.max(np.abs(split.feedback(x) - u)))
        timing = split.last.extra
        if i:  # the first step has no plan to prepare from: it is a whole step
            assert 0 < timing["feedback_time"] < split.last.solve_time
            assert 0 < timing["prepare_time"] < split.last.solve_time
        x, t = plant.apply(u, 0.05), plant.t
    assert diff[0] == 0.0
    assert 0 < max(diff) < 2e-2
    # a step at another time than the prepared one forgets the preparation
    split.prepare(t + 0.05)
    assert split.step(x, t) == pytest.approx(fused.step(x, t), abs=2e-2)


def test_fallback_keeps_the_cartpole_swing_up_alive():
    """The cart-pole swing-up from hanging with a hard track limit |p| <= 0.4: the QP of the
    first warm step (linearised at the plan of a one-step RTI from the guess) is infeasible,
    that step falls back to Ipopt, and RTI takes over from its solution (measured: 1 of 100
    steps fell back, step 1; upright from step 30)."""
    ocp = get_problem("cartpole_mpc", track=0.4, soft_track=False)
    # max_time=None: the fallback converges whatever the machine's load (by default it is
    # capped at 0.9 dt, and a capped iterate changes what follows)
    ctrl = MPC(ocp, "multiple_shooting", N=40, dt=0.05, solver="rti", max_time=None)
    plant = ModelPlant(ocp, integrator="rk4", substeps=10)
    plant.reset(np.zeros(4))
    tr = closed_loop(ctrl, plant, steps=100)
    fell_back = [i for i, status in enumerate(tr.status) if status.startswith("fallback")]
    assert 1 <= len(fell_back) <= 3
    assert not tr.fallback.any()  # the converged solve's control, not the last plan's
    assert tr.success.all() and tr.steps == 100
    assert np.cos(tr.x[-20:, 1]) == pytest.approx(-1.0, abs=1e-3)  # upright, the last second
    assert np.max(np.abs(tr.x[:, 0])) < 0.4 + 1e-3


def test_bad_specs_are_named_errors():
    ocp = get_problem("car_circle")
    for spec, match in (
        ("rti:iterations=0", "iterations"),
        ("rti:hessian='newton'", "hessian"),
        ("rti:qp='nope'", "nope"),
        ("rti:fallback='rti'", "fallback"),
        ("rti:iteration=2", "iterations"),
        ("rti:growth=1.0", "growth"),
        ("rti:fallback_max_time=-1", "fallback_max_time"),
    ):
        with pytest.raises(ValueError, match=match):
            MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver=spec)
    with pytest.raises(TypeError, match="iterations"):
        MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="rti:iterations=1.5")
    with pytest.raises(ValueError, match="min_eig"):
        MPC(ocp, "multiple_shooting", N=20, solver="rti", options={"min_eig": float("inf")})
    with pytest.raises(ValueError, match="hpipm has no option 'fooo'"):  # not a LayoutError
        MPC(ocp, "multiple_shooting", N=20, solver="rti", options={"qp_options": {"fooo": 1}})
    with pytest.raises(ValueError, match="max_time"):
        MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="rti", max_time=0.01)
    with pytest.raises(LayoutError, match="multiple shooting"):
        MPC(ocp, "single_shooting", N=20, dt=0.05, solver="rti")
    soft = get_problem("cartpole_mpc", N=10)  # the soft track limit's slacks: not stage-wise
    with pytest.raises(LayoutError, match="hpipm"):
        MPC(soft, "multiple_shooting", N=10, dt=0.05, solver="rti")
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="rti")
    with pytest.raises(RuntimeError, match="prepare"):
        ctrl.feedback(ocp.meta["x0"])


def test_a_starved_fallback_never_stops_the_loop():
    """The same swing-up with the fallback capped at 2 ms: most steps fail, recover on the
    condensed twin or replay the plan, and the loop still runs every step (the condensed
    QP that daqp refuses to set up is retried, not a crash)."""
    ocp = get_problem("cartpole_mpc", track=0.4, soft_track=False)
    ctrl = MPC(ocp, "multiple_shooting", N=40, dt=0.05, solver="rti:fallback_max_time=0.002")
    plant = ModelPlant(ocp, integrator="rk4", substeps=10)
    plant.reset(np.zeros(4))
    tr = closed_loop(ctrl, plant, steps=60)
    assert tr.steps == 60 and np.all(np.isfinite(tr.u))


def test_the_default_deadline_caps_the_converged_fallback():
    """MPC's default deadline (0.9 dt) reaches the fallback Ipopt of rti, which has no wall
    clock of its own; an explicit cap or max_time=None is left alone."""
    ocp = get_problem("car_circle")
    ctrl = MPC(ocp, "multiple_shooting", N=10, dt=0.05, solver="rti")
    assert ctrl.solver.solver.options["fallback_max_time"] == pytest.approx(0.045)
    assert ctrl.max_time is None  # the QP steps themselves are not capped
    mine = MPC(ocp, "multiple_shooting", N=10, dt=0.05, solver="rti:fallback_max_time=0.2")
    assert mine.solver.solver.options["fallback_max_time"] == 0.2
    free = MPC(ocp, "multiple_shooting", N=10, dt=0.05, solver="rti", max_time=None)
    assert "fallback_max_time" not in free.solver.solver.options
