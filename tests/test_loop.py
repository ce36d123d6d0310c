"""The closed loop with other controllers, and the Trace on disk."""

import numpy as np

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
    # time optimal: T* = 2 from (1, 0); the grid policy chatters near the origin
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
    assert len(rows) == 1 + len(tr.t) and rows[0].startswith("t,px [m]")
    np.testing.assert_allclose(float(rows[1].split(",")[1]), tr.x[0, 0])
