"""The closed loop with other controllers, and the Trace on disk."""

import numpy as np
import pytest

from nmpc.mpc import MPC, Feedback, ModelPlant, Trace, closed_loop
from nmpc.ocp.hjb import solve_ocp
from nmpc.ocp.library import get_problem


def test_hjb_policy_stabilises_the_double_integrator_in_the_closed_loop():
    ocp = get_problem("min_time_double_integrator")
    sol = solve_ocp(ocp, nodes=121, box=[(-1.5, 1.5)] * 2, controls=3, dt=0.05)
    ctrl = Feedback(lambda x, t: sol.policy(x), nx=2, nu=1, dt=0.01)
    plant = ModelPlant(ocp)
    plant.reset([1.0, 0.0])
    tr = closed_loop(ctrl, plant, duration=2.5)
    # time optimal: T* = 2 from (1, 0); the grid policy chatters near the origin (measured:
    # within 0.1 at t = 1.90 s, then at most 0.095 from it)
    reached = np.flatnonzero(np.linalg.norm(tr.x, axis=1) < 0.1)
    assert reached.size and tr.t[reached[0]] < 2.2
    assert np.all(np.linalg.norm(tr.x[reached[0] :], axis=1) < 0.15)


def test_trace_round_trips_through_npz_and_csv(tmp_path):
    ocp = get_problem("car_circle")
    ctrl = MPC(ocp, "multiple_shooting", N=10, dt=0.05)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    tr = closed_loop(ctrl, plant, steps=5, reference=ocp.meta["xr"])
    tr.save(tmp_path / "t.npz")
    back = Trace.load(tmp_path / "t.npz")
    np.testing.assert_array_equal(back.x, tr.x)
    np.testing.assert_array_equal(back.plans, tr.plans)
    assert back.status == tr.status and back.state_names == tr.state_names
    assert back.tracking_rmse() == tr.tracking_rmse()
    tr.save(tmp_path / "t.csv")
    rows = (tmp_path / "t.csv").read_text().splitlines()
    # the loader's JSON line, the labels, one row per sample
    assert len(rows) == 2 + len(tr.t) and rows[1].startswith("t,px [m]")
    np.testing.assert_allclose(float(rows[2].split(",")[1]), tr.x[0, 0])


def tiny_trace() -> Trace:
    """Three samples of a 3-state run against a reference, errors worked out by hand:
    e_0 = (0, 0, 0), e_1 = (3, 4, 12), e_2 = (1, -1, 0)."""
    ref = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [2.0, 2.0, 2.0]])
    x = ref + np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 12.0], [1.0, -1.0, 0.0]])
    return Trace(t=np.array([0.0, 0.1, 0.2]), x=x, u=np.zeros((2, 1)), ref=ref)


def test_tracking_rmse_by_hand():
    tr = tiny_trace()
    # ||e_i||^2 = 0, 169, 2: sqrt(171 / 3) = sqrt(57)
    assert tr.tracking_rmse() == pytest.approx(np.sqrt(57.0), rel=1e-15)
    # the first two components: 0, 25, 2 -> sqrt(27 / 3) = 3
    assert tr.tracking_rmse([0, 1]) == pytest.approx(3.0, rel=1e-15)
    assert tr.tracking_rmse(slice(2, 3)) == pytest.approx(np.sqrt(144.0 / 3), rel=1e-15)
    with pytest.raises(ValueError, match="no reference"):
        Trace(t=np.zeros(2), x=np.zeros((2, 1)), u=np.zeros((1, 1))).tracking_rmse()


def test_benchmark_tracking_metrics_by_hand():
    """benchmarks/cells.py: J_cl = sum_i e_i' Q e_i + du_i' R du_i over the K steps (not the
    last state), the position RMSE and the final position error on the tiny trace."""
    from types import SimpleNamespace

    from nmpc.benchmarks.cells import _tracking_metrics

    tr = tiny_trace()
    u = np.array([[1.0], [2.0]])
    meta = {"Q": np.diag([1.0, 2.0, 0.5]), "R": np.array([[3.0]]), "uref": np.array([0.5])}
    m = _tracking_metrics(
        "quadrotor_hover", SimpleNamespace(meta=meta), tr.t, tr.x, u, tr.ref, [0, 1]
    )
    # e_0 = 0, e_1 = (3, 4, 12): 9 + 32 + 72 = 113; du = 0.5, 1.5: 3 (0.25 + 2.25) = 7.5
    assert m["closed_loop_cost"] == pytest.approx(120.5, rel=1e-15)
    assert m["tracking_rmse"] == pytest.approx(3.0, rel=1e-15)
    assert m["final_position_error"] == pytest.approx(np.sqrt(2.0), rel=1e-15)


def test_scenario_rmse_by_hand():
    """sims.runner.Run.rmse: the true states' position RMSE over t >= the scenario's window."""
    from types import SimpleNamespace

    from nmpc.sims.runner import Run

    tr = tiny_trace()
    tr.x_true = tr.x + np.array([0.0, 0.0, 1.0])  # the measured states are off in z only
    scn = SimpleNamespace(window=0.05, position=[0, 1])
    run = Run(scn, tr, controller=None, estimator=None, build_time=0.0, wall_time=0.0, acted=tr.u)
    assert run.rmse() == pytest.approx(np.sqrt((25.0 + 2.0) / 2), rel=1e-15)  # t = 0.1, 0.2
    scn.window = 1.0  # beyond the run's end: the whole run
    assert run.rmse() == pytest.approx(3.0, rel=1e-15)


def test_a_controller_without_constraints_records_no_margins():
    ocp = get_problem("min_time_double_integrator")
    ctrl = Feedback(lambda x, t: -np.sign(x[:1] + x[1:] * np.abs(x[1:]) / 2), nx=2, nu=1, dt=0.05)
    plant = ModelPlant(ocp)
    plant.reset([1.0, 0.0])
    tr = closed_loop(ctrl, plant, steps=4)
    assert tr.margins.shape == (5, 0) and tr.max_violation() == 0.0


def test_trace_summary_by_hand():
    tr = tiny_trace()
    tr.solve_time, tr.step_time = np.array([0.004, 0.001]), np.array([0.005, 0.003])
    tr.iterations, tr.success = np.array([7, 3]), np.array([True, False])
    tr.fallback, tr.margins = np.array([False, True]), np.array([[0.5, 1.0], [-0.25, 2.0]])
    s = tr.summary()
    # p95 of (1, 4) ms by linear interpolation: 1 + 0.95 * 3 = 3.85 ms
    assert s["solve_time_p95"] == pytest.approx(3.85e-3, rel=1e-12)
    assert (s["solve_time_median"], s["solve_time_max"]) == (0.0025, 0.004)
    assert s["overhead_median"] == pytest.approx(1.5e-3, rel=1e-12)  # (1, 2) ms
    assert (s["iterations_median"], s["failed_steps"], s["fallback_steps"]) == (5.0, 1, 1)
    assert s["max_violation"] == 0.25


@pytest.mark.parametrize("integrator", ["rk4", "cvodes"])
def test_model_plant_integrates_a_time_varying_model_from_t0(integrator):
    """x' = A x + B u + (0, sin 2t) from t0 = 1.3 over 0.2 s against scipy's DOP853."""
    from scipy.integrate import solve_ivp
    from test_transcriptions import TV, tv_disturbance, tv_tracking_ocp

    plant = ModelPlant(tv_tracking_ocp(), integrator=integrator, substeps=10)
    plant.reset(TV["x0"], t0=1.3)
    x = plant.apply(np.array([0.7]), 0.2)
    assert plant.t == pytest.approx(1.5, abs=1e-14)

    def f(t, z):
        return TV["A"] @ z + TV["B"][:, 0] * 0.7 + tv_disturbance(t)

    ref = solve_ivp(f, (1.3, 1.5), TV["x0"], method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
    # RK4 with 10 substeps of 0.02 s: measured 1.2e-9; CVODES at 1e-10: measured 9.8e-10; 10x
    np.testing.assert_allclose(x, ref, rtol=0, atol=1.2e-8 if integrator == "rk4" else 1e-8)
