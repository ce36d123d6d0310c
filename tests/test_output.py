"""Readable output: short reprs, aligned summaries with units, named components, compact plots."""

from __future__ import annotations

import casadi as ca
import imageio.v3 as iio3
import numpy as np
import pytest

from nmpc import MPC, OCP, ModelPlant, closed_loop, solve
from nmpc.mpc import LinearMPC
from nmpc.mpc.ilqr import ILQR
from nmpc.mpc.lqr import LQR
from nmpc.ocp import library, models
from nmpc.ocp.library import get_problem
from nmpc.transcription import solution as solution_module


@pytest.fixture(scope="module")
def quadrotor():
    return solve(get_problem("quadrotor_point_to_point"), "multiple_shooting", N=20)


@pytest.fixture(scope="module")
def car_trace():
    ocp = get_problem("car_circle")
    plant = ModelPlant(ocp)
    plant.reset([0, 0, 0, 0])
    return closed_loop(MPC(ocp, N=10, dt=0.05), plant, steps=8, reference=ocp.meta["xr"])


def test_solution_repr_is_short_and_rounded(quadrotor):
    text = repr(quadrotor)
    assert len(text.splitlines()) <= 10
    assert f"{quadrotor.objective:.6g}" in text and "N = 20 intervals" in text
    assert "nx = 12, nu = 4" in text and "array" not in text


def test_trace_repr_is_short(car_trace):
    text = repr(car_trace)
    assert len(text.splitlines()) <= 10
    assert "nx = 4, nu = 2" in text and "tracking" in text


def test_nlp_repr_is_short(quadrotor):
    nlp = quadrotor.nlp
    text = repr(nlp)
    assert len(text.splitlines()) <= 10
    # multiple shooting, N = 20: 21 states of 12 and 20 controls of 4; equalities: 20 gaps,
    # the initial and the final state, 12 each
    assert f"variables    {21 * 12 + 20 * 4} (252 x, 80 u)" in text
    assert f"constraints  {22 * 12} ({22 * 12} equalities, 0 inequalities)" in text
    assert "parameters   1 (t0)" in text


def test_mpc_and_step_info_reprs_are_short_and_rounded():
    ctrl = MPC(get_problem("car_circle"), N=10, dt=0.05)
    assert repr(ctrl.last) == "StepInfo (no step yet)"
    ctrl.step(np.zeros(4))
    text, info = repr(ctrl), ctrl.last
    assert len(text.splitlines()) <= 10 and "array" not in text
    # multiple shooting, N = 10, nx = 4, nu = 2: 11 x 4 + 10 x 2 = 64 variables,
    # 10 gaps and the initial state, 4 each: 44 constraints
    assert "multiple_shooting, solver ipopt" in text and "N = 10 intervals, T = 0.5 s" in text
    assert "64 variables, 44 constraints" in text and "nx = 4, nu = 2" in text
    assert f"{info.result.status} (success), {info.result.iterations} iterations" in text
    lines = repr(info).splitlines()
    assert len(lines) <= 10 and f"{1e3 * info.result.solve_time:.3g} ms" in repr(info)
    assert lines[1].split() == ["status", info.result.status + ",", "outcome", "success"]
    assert f"cost        {info.result.f:.6g}" in lines


def test_the_other_controllers_say_what_they_are():
    dt = 0.1
    A, B = np.array([[1.0, dt], [0.0, 1.0]]), np.array([[0.5 * dt**2], [dt]])
    lin = LinearMPC(A, B, np.eye(2), [[1.0]], N=10, u_lb=-1, u_ub=1, dt=dt)
    lin.step(np.ones(2))
    text = repr(lin)
    # 10 controls, each with a lower and an upper bound
    assert "10 variables, 20 finite bounds" in text and "N = 10 steps, T = 1 s" in text
    assert f"{lin.last.iterations} iterations" in text and len(text.splitlines()) <= 10
    hover = get_problem("quadrotor_hover")
    lqr = LQR.from_ocp(hover, (hover.meta["xref"], hover.meta["uref"]), dt=0.05)
    assert "constant K" in repr(lqr) and "nx = 12, nu = 4" in repr(lqr)
    assert "last step" not in repr(lqr)  # LQR records no steps
    assert "N = 20 steps, T = 1 s" in repr(ILQR(get_problem("car_circle"), N=20, dt=0.05))


def aligned_at(text: str, column: int) -> bool:
    """Every line has its label in the first column - 2 characters and its text from column."""
    lines = text.splitlines()
    return all(line[column - 2 : column] == "  " and line[column] != " " for line in lines)


def test_trace_summary_is_a_dict_that_prints_aligned_with_units(car_trace):
    s = car_trace.summary()
    assert s["steps"] == 8 and s["failed_steps"] == 0  # still the numbers, in seconds
    assert aligned_at(str(s), len("iterations") + 2)
    median_ms = 1e3 * float(np.median(car_trace.solve_time))
    assert f"solve time  median {median_ms:.3g} ms" in str(s)


def test_solution_summary_aligns_and_names_the_final_state(quadrotor):
    text = quadrotor.summary()
    assert aligned_at(text, len("final state") + 2)
    assert "px = 1 m" in text and "r = 0 rad/s" in text  # target (1, 1, 1) at rest
    assert f"solve {1e3 * quadrotor.solve_time:.3g} ms" in text and "T = 2 s" in text


def test_components_by_name_are_labels():
    def declared(by_list: bool) -> OCP:
        ocp = OCP("named")
        if by_list:
            x = ocp.state(["p [m]", "v [m/s]"])
            u = ocp.control(["a [m/s^2]"])
        else:
            x = ocp.state("x", 2, labels=["p [m]", "v [m/s]"])
            u = ocp.control("u", 1, labels=["a [m/s^2]"])
        ocp.dynamics(ca.vertcat(x[1], u))
        ocp.running_cost(u**2)
        ocp.initial_state([0, 0])
        ocp.final_state([1, 0])
        ocp.horizon(2.0)
        return ocp

    a, b = declared(True), declared(False)
    assert a.compile().state_names == ["p [m]", "v [m/s]"] == b.compile().state_names
    assert a.compile().control_names == ["a [m/s^2]"]
    # rest to rest over 1 m in 2 s: u* = 1.5 (1 - t), J* = int u^2 = 1.5 (analytic)
    sa = solve(a, "polynomial", N=10, order=1, segments=1)
    assert sa.objective == pytest.approx(1.5, rel=1e-9)
    second = a.state(["q", "w"])  # the next unnamed vector gets the next free name
    assert second.shape == (2, 1) and [v.name for v in a.states] == ["x", "x1"]


@pytest.mark.parametrize(
    "bad, error",
    [
        ([], ValueError),
        (["p", "p"], ValueError),
        (["p", 3], TypeError),
        ([""], TypeError),
    ],
)
def test_bad_component_names(bad, error):
    with pytest.raises(error, match="component name"):
        OCP().state(bad)


def test_component_names_and_labels_or_size_conflict():
    with pytest.raises(ValueError, match="labels"):
        OCP().state(["p", "v"], labels=["p", "v"])
    with pytest.raises(ValueError, match="size 3"):
        OCP().control(["a", "b"], 3)


@pytest.mark.parametrize(
    "problem, labels",
    [
        ("cartpole_swingup", models.CARTPOLE_LABELS),
        ("cartpole_mpc", models.CARTPOLE_LABELS),
        ("bryson_denham", models.DOUBLE_INTEGRATOR_LABELS),
        ("min_time_double_integrator", models.DOUBLE_INTEGRATOR_LABELS),
        ("quadrotor_point_to_point", models.QUADROTOR_LABELS),
        ("quadrotor_hover", models.QUADROTOR_LABELS),
        ("car_circle", models.BICYCLE_LABELS),
    ],
)
def test_library_problems_name_their_components_from_the_models(problem, labels):
    pr = library.get_problem(problem).compile()
    assert pr.state_names == list(labels.states) and pr.control_names == list(labels.controls)


def test_quadrotor_plot_is_a_compact_grid_of_named_panels(quadrotor, tmp_path):
    path = tmp_path / "quad.png"
    fig = quadrotor.plot()
    quadrotor.plot(path)
    height_px = iio3.imread(path).shape[0]
    assert height_px == round(fig.get_size_inches()[1] * solution_module.DPI)
    assert height_px <= 1400  # was 16 stacked panels, 2904 px
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 5  # positions, velocities, angles, rates, thrusts
    ylabels = [ax.get_ylabel() for ax in panels]
    assert ylabels == [
        "position [m]",
        "velocity [m/s]",
        "angle [rad]",
        "angular rate [rad/s]",
        "thrust [N]",
    ]
    # every state and control is drawn once, under its own name, with its own data
    drawn = {
        line.get_label(): line
        for ax in panels
        for line in ax.get_lines()
        if line.get_label()[0] != "_"
    }
    names = [n.split(" [")[0] for n in quadrotor.state_names + quadrotor.control_names]
    assert sorted(drawn) == sorted(names)
    for i, name in enumerate(names[:12]):
        np.testing.assert_array_equal(drawn[name].get_ydata(), quadrotor.x_fine[:, i])
    t = drawn["f1"].get_xdata()
    np.testing.assert_allclose(drawn["f3"].get_ydata(), quadrotor.control(t)[:, 2])
    # the title sits above the panels, not on them
    fig.canvas.draw()
    title = fig._suptitle.get_window_extent()
    assert all(title.y0 >= ax.get_tightbbox().y1 - 1 for ax in panels)
