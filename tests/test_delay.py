"""Delay compensation (issue 12): every command equals what the controller would send from the
true state at the moment the command takes effect, for MPC on two transcriptions, LQR and iLQR;
the MuJoCo drone flies its figure-eight and hovers behind one and two periods of delay."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from nmpc.mpc import MPC, Controller, DelayCompensation, ModelPlant, Plant, closed_loop
from nmpc.mpc.ilqr import ILQR
from nmpc.mpc.lqr import LQR
from nmpc.ocp.problem import OCP
from nmpc.sims.runner import run
from nmpc.sims.scenarios import Mismatch, build

DT = 0.05


def oscillator(stiffness: float = 1.0) -> OCP:
    """p'' = -stiffness p - 0.5 p' + u, |u| <= 2, cost integral of |x|^2 + 0.1 u^2."""
    ocp = OCP("oscillator")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1, lb=-2.0, ub=2.0)
    ocp.dynamics(ca.vertcat(x[1], -stiffness * x[0] - 0.5 * x[1] + u))
    ocp.running_cost(ca.sumsqr(x) + 0.1 * u**2)
    ocp.initial_state()
    ocp.horizon(20 * DT)
    return ocp


class DelayedPlant(Plant):
    """The model plant (CVODES) with each command acting 'tau' seconds after it is sent;
    records the true state at the moment each command takes effect."""

    def __init__(self, ocp: OCP, tau: float, u_idle: np.ndarray) -> None:
        self.model, self.tau, self.u_idle = ModelPlant(ocp), tau, np.asarray(u_idle, float)
        self.nx, self.nu = self.model.nx, self.model.nu

    def reset(self, x0, t0: float = 0.0):
        self.queue = [(-np.inf, self.u_idle)]
        self.at_action: list[np.ndarray] = []
        return self.model.reset(x0, t0)

    @property
    def state(self):
        return self.model.state

    @property
    def t(self) -> float:
        return self.model.t

    def apply(self, u, dt: float):
        t0 = self.t
        self.queue.append((t0 + self.tau, np.asarray(u, float)))
        eps = 1e-9  # times within eps are one instant
        cuts = [t0, *sorted(s for s, _ in self.queue if t0 + eps < s < t0 + dt - eps), t0 + dt]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            if any(abs(s - a) < eps for s, _ in self.queue):
                self.at_action.append(self.state)
            acting = [v for s, v in self.queue if s <= a + eps][-1]
            self.model.apply(acting, b - a)
        return self.state


# max_time=None: the MPCs are compared with cold-started solves to 4e-7, which a capped solve
# on a busy machine would not meet
CONTROLLERS = {
    "mpc-multiple-shooting": lambda ocp: MPC(
        ocp, "multiple_shooting:substeps=2", N=20, dt=DT, max_time=None
    ),
    "mpc-collocation": lambda ocp: MPC(ocp, "collocation", N=20, dt=DT, max_time=None),
    "lqr": lambda ocp: LQR.from_ocp(ocp, (np.zeros(2), np.zeros(1)), DT),
    "ilqr": lambda ocp: ILQR(ocp, N=20, dt=DT, substeps=2, tol=1e-12),
}


@pytest.mark.parametrize(
    ("name", "delay", "delay_time"),
    [(n, 2, 0.0) for n in CONTROLLERS] + [("mpc-collocation", 1, 0.02)],
    ids=[f"{n}-2-periods" for n in CONTROLLERS] + ["mpc-collocation-1.4-periods"],
)
def test_each_command_is_the_controllers_answer_at_the_state_where_it_acts(name, delay, delay_time):
    ocp = oscillator()
    tau = delay * DT + delay_time
    plant = DelayedPlant(ocp, tau, np.zeros(1))
    ctrl = DelayCompensation(CONTROLLERS[name](ocp), ocp, delay, delay_time=delay_time, u0=[0.0])
    plant.reset([1.0, 0.0])
    trace = closed_loop(ctrl, plant, steps=30)
    fresh = CONTROLLERS[name](ocp)  # a second, cold-started controller as the reference
    worst = 0.0
    for k in range(0, 30 - delay - 1, 3):
        x_act = plant.at_action[k]
        if isinstance(fresh, ILQR | MPC):
            fresh.reset()
        worst = max(worst, float(np.max(np.abs(trace.u[k] - fresh.step(x_act, k * DT + tau)))))
    print(f"\n{name} behind {tau / DT:g} periods: max |u_k - u(x(t_k + tau))| = {worst:.1e}")
    # measured 3.3e-8 (MPC), 4e-9 (iLQR), 3.5e-9 (LQR): RK4 prediction against CVODES and the
    # solver's tolerance; 10x
    assert worst < 4e-7
    assert trace.success.all()
    assert abs(ctrl.last.extra["delay"] - tau) < 1e-12
    if ctrl.last.plan_x is not None:  # the plan starts where the command will act
        assert np.allclose(ctrl.last.plan_x[0], ctrl.last.extra["predicted_state"], atol=1e-9)
        assert ctrl.last.plan_t[0] == pytest.approx(trace.t[-2] + tau)


def test_uncompensated_delay_costs_more_than_compensated():
    ocp = oscillator(stiffness=-4.0)  # unstable: p'' = 4 p - 0.5 p' + u
    costs = {}
    for label, wrap in (("compensated", True), ("plain", False)):
        plant = DelayedPlant(ocp, 8 * DT, np.zeros(1))
        mpc = MPC(ocp, "multiple_shooting", N=20, dt=DT)
        ctrl = DelayCompensation(mpc, ocp, 8, u0=[0.0]) if wrap else mpc
        plant.reset([0.2, 0.0])
        tr = closed_loop(ctrl, plant, steps=60)
        costs[label] = float(np.sum(tr.x[1:] ** 2) * DT)
    print(f"\nsum |x|^2 dt behind 8 periods: {costs}")
    assert costs["compensated"] < 0.7 * costs["plain"]  # measured 0.197 against 0.414


def test_computation_time_can_count_as_delay():
    ocp = oscillator()
    ctrl = DelayCompensation(MPC(ocp, N=20, dt=DT), ocp, 1, computation="measured")
    ctrl.step(np.array([1.0, 0.0]), 0.0)
    assert ctrl.last.extra["delay"] == pytest.approx(DT)  # nothing measured before the first
    ctrl.step(np.array([0.9, -0.1]), DT)
    assert DT < ctrl.last.extra["delay"] < DT + 1.0
    fixed = DelayCompensation(MPC(ocp, N=20, dt=DT), ocp, computation=0.01)
    fixed.step(np.array([1.0, 0.0]), 0.0)
    assert fixed.last.extra["delay"] == pytest.approx(0.01)


def test_bad_delay_input_is_named():
    ocp = oscillator()
    mpc = MPC(ocp, N=5, dt=DT)
    with pytest.raises(TypeError, match="controller must be a Controller"):
        DelayCompensation("mpc", ocp, 1)
    with pytest.raises(TypeError, match="model must be an OCP"):
        DelayCompensation(mpc, "ocp", 1)
    with pytest.raises(TypeError, match="delay must be an integer"):
        DelayCompensation(mpc, ocp, 1.5)
    with pytest.raises(ValueError, match="delay must be a non-negative integer"):
        DelayCompensation(mpc, ocp, -1)
    with pytest.raises(ValueError, match="delay_time must be"):
        DelayCompensation(mpc, ocp, 1, delay_time=-0.1)
    with pytest.raises(ValueError, match="computation must be"):
        DelayCompensation(mpc, ocp, 1, computation="always")
    with pytest.raises(ValueError, match="u0 must have 1 entries"):
        DelayCompensation(mpc, ocp, 1, u0=[0.0, 0.0])
    other = OCP("other")
    x = other.state("x", 3)
    other.control("u")
    other.dynamics(-x)
    other.horizon(1.0)
    with pytest.raises(ValueError, match="the model has 3 states"):
        DelayCompensation(mpc, other, 1)
    assert isinstance(DelayCompensation(mpc, ocp, 0), Controller)


#: the shortened figure-eight: the 1.5 s speed ramp, then half a lap (one lobe) at full speed,
#: the RMSE over that half lap
FIGURE8 = 3.5


@pytest.fixture(scope="module")
def figure8_no_delay():
    return run(build("drone", "figure8"), duration=FIGURE8)


@pytest.mark.parametrize("delay", [1, 2])
def test_drone_figure8_behind_one_and_two_periods(delay, figure8_no_delay):
    res = run(build("drone", "figure8", Mismatch(delay=delay)), duration=FIGURE8)
    base = figure8_no_delay.rmse()
    print(
        f"\nfigure8 at 20 Hz behind {delay} period(s): RMSE {res.rmse() * 1e3:.2f} mm against "
        f"{base * 1e3:.2f} mm without delay, over t >= {res.window} s"
    )
    assert res.rmse() <= 2 * base
    # no failed step: each solve converged or (under the default deadline) was capped
    assert res.trace.summary()["failed_steps"] == 0 and not res.trace.failure


def test_drone_hovers_within_2_cm_behind_one_period():
    res = run(build("drone", "hover", Mismatch(delay=1)))
    tr = res.trace
    held = tr.t >= res.window
    err = np.linalg.norm(tr.x_true[held, :3] - tr.ref[held, :3], axis=1)
    print(f"\nhover behind one period: max error {err.max() * 1e3:.2f} mm over t >= {res.window} s")
    assert err.max() < 0.02
    assert tr.summary()["failed_steps"] == 0 and not tr.failure  # converged or capped
