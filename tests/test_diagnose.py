"""NaN and inf diagnosis (issue 13, item 5): the first offender is named with its function
entry, node, time, state and control. The node is checked against an independent RK4
integration in numpy of the same zero-thrust start."""

import re

import casadi as ca
import numpy as np
import pytest

from nmpc.ocp import OCP
from nmpc.transcription import get_method, solve
from nmpc.transcription.diagnose import diagnose
from nmpc.transcription.guess import initial_guess
from nmpc.transcription.nlp import nlp_parameters

N, T = 50, 1.0


def rocket() -> OCP:
    """A Goddard-like rocket: h' = v, v' = (u - D) / m - 1 / h^2, m' = -2 u with the drag
    D = 310 v^2 exp(-500 (h - 1)); from zero thrust it falls and the drag term overflows."""
    ocp = OCP("rocket")
    x = ocp.state("x", 3, labels=["h", "v", "m"])
    u = ocp.control("u", lb=0.0, ub=3.5)
    h, v, m = x[0], x[1], x[2]
    drag = 310 * v**2 * ca.exp(-500 * (h - 1))
    ocp.dynamics([v, (u - drag) / m - 1 / h**2, -2 * u])
    ocp.maximize(h)
    ocp.path_constraint(m >= 0.6)
    ocp.initial_state([1.0, 0.0, 1.0])
    ocp.horizon(T)
    return ocp


def first_blow_up() -> int:
    """The interval k whose RK4 step from x_k (u = 0) ends in inf or NaN, in numpy."""

    def f(x):
        h, v, m = x
        with np.errstate(all="ignore"):
            return np.array([v, -310 * v**2 * np.exp(-500 * (h - 1)) / m - 1 / h**2, 0.0])

    x, dt = np.array([1.0, 0.0, 1.0]), T / N
    for k in range(N):
        with np.errstate(all="ignore"):
            k1 = f(x)
            k2 = f(x + dt / 2 * k1)
            k3 = f(x + dt / 2 * k2)
            k4 = f(x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.isfinite(x)):
            return k
    raise AssertionError("no blow-up")


def test_the_rocket_drag_overflow_names_the_dynamics_entry_and_the_node():
    sol = solve(rocket(), "single_shooting", N=N)
    assert not sol.success
    assert "Invalid_Number" in sol.status
    k = first_blow_up()
    print("\n" + sol.diagnosis)
    assert sol.diagnosis.startswith("at the start point, the state becomes inf")
    assert "dynamics entry 1 (v')" in sol.diagnosis  # the drag acts on v
    assert f"node {k} (t = {k * T / N:.6g})" in sol.diagnosis
    assert "u = [0.]" in sol.diagnosis  # the zero-thrust guess
    x = [float(v) for v in re.search(r"x = \[([^\]]*)\]", sol.diagnosis).group(1).split(",")]
    assert x[0] < 1.0 and x[1] < 0.0 and x[2] == 1.0  # falling, full mass
    assert "diagnosis" in sol.summary()


def test_a_nan_in_a_path_constraint_and_in_the_cost_is_named():
    ocp = OCP("sqrt")
    x = ocp.state("x", guess=lambda t: 1.0 - 2.0 * t)  # negative from t = 1/2
    u = ocp.control("u")
    ocp.dynamics(u)
    ocp.running_cost(u**2)
    ocp.path_constraint(ca.sqrt(x) <= 2)
    ocp.initial_state([1.0])
    ocp.final_state([0.0])
    ocp.horizon(1.0)
    nlp = get_method("multiple_shooting", N=10).transcribe(ocp)
    p = nlp_parameters(nlp)
    msg = diagnose(nlp, initial_guess(nlp), p)
    assert msg.startswith("path constraint 0 is nan at node 6 (t = 0.6)")  # x(0.6) = -0.2
    ocp2 = OCP("log")
    x = ocp2.state("x", guess=lambda t: 1.0 - 2.0 * t)
    u = ocp2.control("u")
    ocp2.dynamics(u)
    ocp2.running_cost(ca.log(x) ** 2 + u**2)
    ocp2.initial_state([1.0])
    ocp2.horizon(1.0)
    nlp = get_method("collocation", N=10).transcribe(ocp2)
    msg = diagnose(nlp, initial_guess(nlp), nlp_parameters(nlp))
    assert msg.startswith("running cost is inf at node 5 (t = 0.5), where x = [0.]")  # log 0


def test_a_finite_start_gets_no_diagnosis():
    sol = solve(rocket(), "multiple_shooting", N=N)
    assert sol.diagnosis == "" or "last iterate" in sol.diagnosis
    nlp = sol.nlp
    assert diagnose(nlp, initial_guess(nlp), sol.p) is None


@pytest.mark.parametrize("method", ["multiple_shooting", "collocation"])
def test_a_non_finite_initial_state_is_named(method):
    ocp = OCP("bad")
    x = ocp.state("x")
    ocp.control("u")
    ocp.dynamics(1 / x)
    ocp.initial_state()
    ocp.horizon(1.0)
    nlp = get_method(method, N=4).transcribe(ocp)
    w = initial_guess(nlp, np.zeros(1))
    w[nlp.state_slots[0].ravel()] = np.nan
    msg = diagnose(nlp, w, nlp_parameters(nlp, np.zeros(1)))
    assert msg.startswith("the initial state is not finite")
