"""Bad input gets a clear error naming the problem (issue 2, item 5): the cases that need a
whole problem; the argument checks of every entry point are rows of test_bad_inputs.py."""

import casadi as ca
import numpy as np
import pytest

from nmpc.ocp import OCP
from nmpc.ocp.library import get_problem
from nmpc.transcription import solve


def small() -> tuple[OCP, ca.SX, ca.SX]:
    ocp = OCP("small")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1, lb=-1, ub=1)
    ocp.initial_state([1, 0])
    ocp.horizon(2.0)
    return ocp, x, u


def test_missing_dynamics():
    ocp, x, u = small()
    ocp.running_cost(u**2)
    with pytest.raises(ValueError, match="no dynamics"):
        solve(ocp)


def test_dynamics_of_wrong_shape():
    ocp, x, u = small()
    ocp.dynamics(ca.vertcat(x[1], u, u))
    with pytest.raises(ValueError, match="3 entries but the OCP declares 2 states"):
        solve(ocp)


def test_undeclared_symbol():
    ocp, x, u = small()
    z = ca.SX.sym("z")
    ocp.dynamics(ca.vertcat(x[1], u * z))
    with pytest.raises(ValueError, match=r"did not declare.*\['z'\]"):
        solve(ocp)


def test_initial_state_outside_bounds():
    ocp = OCP()
    ocp.state("x", 1, lb=0, ub=1)
    u = ocp.control("u")
    ocp.dynamics(u)
    ocp.initial_state(2.0)
    ocp.horizon(1.0)
    with pytest.raises(ValueError, match=r"initial state x\[0\] = 2.0 outside \[0.0, 1.0\]"):
        solve(ocp)


def test_infeasible_problem_returns_a_failed_solution():
    ocp = get_problem("min_time_double_integrator")
    ocp.free_time(0.5, 1.5, 1.0)  # T* = 2 is out of reach
    sol = solve(ocp, "multiple_shooting", N=20)
    assert not sol.success
    assert "Infeasible" in sol.status or "Restoration" in sol.status
    assert "FAILED" in sol.summary()


def test_missing_initial_state_and_parameter():
    ocp = OCP()
    x = ocp.state("x")
    u = ocp.control("u")
    k = ocp.parameter("k")
    ocp.dynamics(k * u)
    ocp.running_cost(u**2 + x**2)
    ocp.initial_state()
    ocp.horizon(1.0)
    with pytest.raises(ValueError, match="parametric initial state"):
        solve(ocp, params={"k": 1.0})
    with pytest.raises(ValueError, match="parameter 'k' has no value"):
        solve(ocp, x0=[1.0])


def test_reference_with_free_time_is_rejected():
    ocp = OCP()
    x = ocp.state("x")
    u = ocp.control("u")
    r = ocp.reference("r", np.sin)
    ocp.dynamics(u)
    ocp.running_cost((x - r) ** 2)
    ocp.minimize_time()
    with pytest.raises(ValueError, match="fixed horizon"):
        solve(ocp)


def test_mpc_and_loop_misuse_is_named():
    from nmpc.mpc import MPC, ModelPlant, closed_loop

    ocp = get_problem("car_circle")
    ctrl = MPC(ocp, "multiple_shooting", N=5, dt=0.05)
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    with pytest.raises(ValueError, match="differs from the controller's interval"):
        closed_loop(ctrl, plant, steps=2, dt=0.1)
    free = OCP()
    free.state("x")
    u = free.control("u", lb=-1, ub=1)
    free.dynamics(u)
    free.initial_state()
    free.final_state([0.0])
    free.minimize_time()
    with pytest.raises(ValueError, match="fixed horizon"):
        MPC(free, "multiple_shooting", N=5, terminal_cost="lqr", target=([0.0], [0.0]))
    with pytest.raises(ValueError, match="give dt for a uniform grid"):
        MPC(ocp, "multiple_shooting", grid=[0, 0.5, 1.0], dt=0.1)


def test_bad_grids_are_refused():
    from nmpc.transcription import MultipleShooting

    for grid in ([-0.1, 0.5, 1.0], [0.0, 0.5, 1.1], [0.0, 0.6, 0.5, 1.0], [0.0], [[0.0, 1.0]]):
        with pytest.raises(ValueError, match="grid must increase strictly from 0 to 1"):
            MultipleShooting(grid=grid)
