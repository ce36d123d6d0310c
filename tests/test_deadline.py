"""The default deadline (issue 12, must-show 6): every solve capped at 0.9 of the control
period, each miss flagged and counted. The timing claim itself (no step beyond 1.2 periods)
is a benchmark: python -m nmpc.benchmarks.deadline."""

import numpy as np
import pytest

from nmpc.mpc import MPC, ModelPlant, closed_loop
from nmpc.mpc.mpc import DEADLINE_MARGIN
from nmpc.ocp.library import get_problem


def pushed_cartpole(steps: int = 200, **options):
    """The cart-pole swing-up by MPC, its pole pushed by 6 rad/s every 50 steps: after each
    push an uncapped solve takes up to about 70 periods (see the benchmark)."""
    ocp = get_problem("cartpole_mpc")
    ctrl = MPC(ocp, "multiple_shooting", N=40, dt=0.05, **options)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))

    def push(i, _):
        if i % 50 == 49:
            x = plant.state.copy()
            x[3] += 6.0
            plant.reset(x, plant.t)

    return ctrl, closed_loop(ctrl, plant, steps=steps, callback=push)


def test_the_default_cap_is_the_period_less_the_margin():
    ocp = get_problem("car_circle")
    assert DEADLINE_MARGIN == 0.1
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05)
    assert ctrl.max_time == pytest.approx(0.045, rel=1e-15)
    assert MPC(ocp, "multiple_shooting", N=20, dt=0.02).max_time == pytest.approx(0.018)
    assert MPC(ocp, "multiple_shooting", N=20, dt=0.05, max_time=None).max_time is None
    assert MPC(ocp, "multiple_shooting", N=20, dt=0.05, max_time=0.01).max_time == 0.01
    # a solver without a wall-time limit: no cap, misses are still flagged
    assert MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="sqp").max_time is None
    with pytest.raises(TypeError, match="max_time must be a number of seconds, 'period' or None"):
        MPC(ocp, "multiple_shooting", N=20, max_time="soon")
    with pytest.raises(ValueError, match="max_time must be a positive"):
        MPC(ocp, "multiple_shooting", N=20, max_time=-1.0)
    with pytest.raises(TypeError, match="max_time must be a number"):
        MPC(ocp, "multiple_shooting", N=20, max_time=True)


def test_a_tiny_cap_stops_every_solve_and_its_iterate_is_applied():
    """The cap reaches the solver: at 1e-4 s every solve stops at it (Ipopt checks once per
    iteration, so it stops after the first), is flagged capped and not fallback."""
    ctrl, tr = pushed_cartpole(steps=5, max_time=1e-4)
    assert set(tr.status) == {"Maximum_WallTime_Exceeded"}
    assert tr.capped.all() and not tr.fallback.any() and np.all(np.isfinite(tr.u))
    assert np.all(tr.solve_time >= 1e-4)
    assert tr.summary()["failed_steps"] == 0 and tr.summary()["capped_steps"] == 5


def test_every_deadline_miss_of_a_disturbed_run_is_flagged_and_counted():
    ctrl, tr = pushed_cartpole()
    assert tr.period == ctrl.dt == pytest.approx(0.05)
    # the flag is the solve time, as StepInfo measures it, against the period
    np.testing.assert_array_equal(tr.deadline_missed, tr.solve_time > tr.period)
    s = tr.summary()
    assert s["deadline_misses"] == tr.deadline_missed.sum() and s["period"] == tr.period
    assert f"{s['deadline_misses']} steps missed the control period of 50 ms" in str(s)
    # a solve stopped by the clock ran at least to the cap (0.9 dt) and was applied
    by_time = np.array(tr.status) == "Maximum_WallTime_Exceeded"
    assert np.all(tr.solve_time[by_time] >= 0.9 * 0.05)
    np.testing.assert_array_equal(tr.capped, by_time)
    # a capped solve is never a fallback; what the cap leads to later (a cart far off its
    # track whose solves fail and replay the plan) depends on the machine's load, so only the
    # bookkeeping is asserted: fallbacks are failed steps, and every control is finite
    assert not np.any(tr.fallback & (tr.capped | tr.success)) and np.all(np.isfinite(tr.u))
    # a step neither converged nor capped is counted failed (under load a capped iterate can
    # lead to a later solve that stops otherwise, so their number is not fixed)
    assert s["failed_steps"] == np.sum(~(tr.success | tr.capped))
