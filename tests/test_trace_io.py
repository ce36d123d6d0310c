"""No run loses its results (issue 14): a Trace round-trips through .npz and .csv with every
field for every controller type, closed_loop attaches the steps that finished to any exception
it raises (and saves them when asked), Ctrl-C comes back as KeyboardInterrupt, and output
paths are checked before any work."""

from __future__ import annotations

import dataclasses
import os
import signal
import threading

import casadi as ca
import numpy as np
import pytest

from nmpc.mpc import MPC, Feedback, ModelPlant, Trace, closed_loop
from nmpc.mpc.ekf import EKF
from nmpc.mpc.ilqr import ILQR
from nmpc.mpc.linear import LinearMPC
from nmpc.mpc.lqr import LQR
from nmpc.ocp.problem import OCP
from nmpc.transcription.interrupt import Interrupted

DT = 0.05


def oscillator(constrained: bool = True) -> OCP:
    """p'' = -p - 0.5 p' + u, |u| <= 2, with p measured (std 0.01) and a path constraint
    |p'| <= 3 (left out for iLQR, which takes control bounds only)."""
    ocp = OCP("oscillator")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1, lb=-2.0, ub=2.0)
    ocp.dynamics(ca.vertcat(x[1], -x[0] - 0.5 * x[1] + u))
    ocp.running_cost(ca.sumsqr(x) + 0.1 * u**2)
    if constrained:
        ocp.path_constraint(x[1], lb=-3.0, ub=3.0)
    ocp.measurement("position", x[0], std=0.01)
    ocp.initial_state()
    ocp.horizon(20 * DT)
    return ocp


CONTROLLERS = {
    "mpc": lambda ocp: MPC(ocp, "multiple_shooting", N=10, dt=DT),
    "lqr": lambda ocp: LQR.from_ocp(ocp, (np.zeros(2), np.zeros(1)), DT),
    "feedback": lambda ocp: Feedback(lambda x, t: -x[:1], nx=2, nu=1, dt=DT),
    "ilqr": lambda ocp: ILQR(ocp, N=10, dt=DT),
    "linear_mpc": lambda ocp: LinearMPC.from_ocp(ocp, DT),
}


def reference(t: np.ndarray) -> np.ndarray:
    """(len(t), 2): a sine to track, with one NaN and one inf sample to round-trip."""
    r = np.column_stack([np.sin(t), np.cos(t)])
    r[np.isclose(t, 2 * DT), 0] = np.nan
    r[np.isclose(t, 3 * DT), 1] = np.inf
    return r


def run(name: str, estimator: bool = False, steps: int = 6, **kw) -> Trace:
    ocp = oscillator(constrained=name != "ilqr")
    plant = ModelPlant(ocp)
    plant.reset([0.5, 0.0])
    est = None
    if estimator:
        est = EKF(ocp, process_std=0.01)
        est.reset([0.5, 0.0], 0.0)
    return closed_loop(
        CONTROLLERS[name](ocp), plant, steps=steps, reference=reference, estimator=est, **kw
    )


def assert_same(back: Trace, tr: Trace) -> None:
    """Every field equal, NaN where NaN, arrays of the same shape and kind."""
    for f in dataclasses.fields(Trace):
        a, b = getattr(tr, f.name), getattr(back, f.name)
        if a is None or b is None:
            assert a is None and b is None, f.name
        elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            a, b = np.asarray(a), np.asarray(b)
            assert a.shape == b.shape, (f.name, a.shape, b.shape)
            assert a.dtype.kind == b.dtype.kind or {a.dtype.kind, b.dtype.kind} <= {"f", "i"}
            np.testing.assert_array_equal(b, a, err_msg=f.name)  # NaN equals NaN here
        else:
            assert list(b) == list(a) if isinstance(a, list) else b == a, f.name


CASES = [(n, False) for n in CONTROLLERS] + [("mpc", True), ("lqr", True)]


@pytest.mark.parametrize(("name", "estimator"), CASES, ids=[f"{n}{'-ekf' * e}" for n, e in CASES])
@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_trace_round_trips_with_every_field(tmp_path, name, estimator, suffix):
    tr = run(name, estimator)
    tr.cost[1] = -np.inf  # a non-finite value in a per-step field too
    assert np.isnan(tr.ref[2, 0]) and np.isinf(tr.ref[3, 1])
    assert (tr.x_hat is not None) == estimator
    path = tmp_path / f"deep/dir/{name}{suffix}"  # a missing directory is created
    tr.save(path)
    assert sorted(os.listdir(path.parent)) == [path.name]  # nothing else, no temporary file
    back = Trace.load(path)
    assert_same(back, tr)
    assert back.tracking_rmse(start=4 * DT) == tr.tracking_rmse(start=4 * DT)


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_a_hand_built_trace_without_step_records_round_trips(tmp_path, suffix):
    tr = Trace(t=np.arange(4.0), x=np.arange(8.0).reshape(4, 2), u=np.ones((3, 1)))
    tr.save(tmp_path / f"t{suffix}")
    back = Trace.load(tmp_path / f"t{suffix}")
    np.testing.assert_array_equal(back.x, tr.x)
    np.testing.assert_array_equal(back.u, tr.u)
    assert back.solve_time.size == 0 and back.status == []


def test_csv_columns_are_named_over_their_values(tmp_path):
    """The LQR trace had 6 names over 12 values: each label now sits over its own column."""
    tr = run("lqr")
    tr.save(tmp_path / "t.csv")
    lines = (tmp_path / "t.csv").read_text().splitlines()
    labels = lines[1].split(",")
    first = lines[2].split(",")
    assert len(labels) == len(first) and len(lines) == 2 + len(tr.t)
    row = dict(zip(labels, first, strict=True))
    assert float(row["t"]) == tr.t[0] and float(row["x[0]"]) == tr.x[0, 0]
    assert float(row["u[0]"]) == tr.u[0, 0] and float(row["ref[1]"]) == tr.ref[0, 1]
    assert int(row["iterations"]) == tr.iterations[0]
    named = run("mpc")  # an OCP controller: its state and control names
    named.save(tmp_path / "n.csv")
    assert (tmp_path / "n.csv").read_text().splitlines()[1].startswith("t,x[0],x[1],")


@pytest.mark.parametrize("bad", ["run.txt", "run", "run.npz.bak"])
def test_the_suffix_picks_the_format_and_any_other_is_an_error(tmp_path, bad):
    tr = run("feedback", steps=2)
    with pytest.raises(ValueError, match=r"path must end in one of \('.npz', '.csv'\)"):
        tr.save(tmp_path / bad)
    assert os.listdir(tmp_path) == []  # not run.txt.npz
    with pytest.raises(ValueError, match="path must end in one of"):
        Trace.load(tmp_path / bad)


def test_a_file_or_directory_in_the_way_is_named(tmp_path):
    tr = run("feedback", steps=2)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="cannot create its directory.*'.*file' is a file"):
        tr.save(tmp_path / "file" / "sub" / "t.npz")
    (tmp_path / "dir.npz").mkdir()
    with pytest.raises(ValueError, match="is a directory"):
        tr.save(tmp_path / "dir.npz")


def test_a_reference_that_raises_at_step_40_leaves_a_40_step_trace(tmp_path):
    """The reference is evaluated as the run reaches each sample, so the user's error at
    t_40 comes out of closed_loop with the 40 finished steps, which are also saved."""
    ocp = oscillator()
    plant = ModelPlant(ocp)
    plant.reset([0.5, 0.0])
    calls = []

    def ref(t: np.ndarray) -> np.ndarray:
        calls.append(t.copy())
        if t[-1] >= 40 * DT - 1e-9:
            raise LookupError("no reference beyond t = 2 s")
        return np.column_stack([np.sin(t), np.cos(t)])

    ctrl = CONTROLLERS["mpc"](ocp)
    with pytest.raises(LookupError, match="no reference beyond") as info:
        closed_loop(ctrl, plant, steps=60, reference=ref, save=tmp_path / "partial.npz")
    tr = info.value.trace
    assert tr.steps == 40 and len(tr.t) == 41 and len(calls) == 41
    np.testing.assert_allclose(tr.t, DT * np.arange(41), atol=1e-12)
    assert np.all(tr.success) and len(tr.status) == 40 and tr.plans.shape[0] == 40
    # the reference of the 40 samples reached, NaN at the one where it raised
    np.testing.assert_array_equal(tr.ref[:40, 0], np.sin(tr.t[:40]))
    assert np.all(np.isnan(tr.ref[40]))
    assert tr.failure == "LookupError: no reference beyond t = 2 s"
    np.testing.assert_array_equal(tr.x[-1], plant.state)  # the state the plant is in
    assert_same(Trace.load(tmp_path / "partial.npz"), tr)


def test_a_plant_error_and_a_callback_error_keep_the_finished_steps():
    ocp = oscillator()
    plant = ModelPlant(ocp)
    plant.reset([0.5, 0.0])

    def stop(i, ctrl):
        if i == 6:
            raise RuntimeError("the renderer broke")

    with pytest.raises(RuntimeError, match="renderer") as info:
        closed_loop(CONTROLLERS["lqr"](ocp), plant, steps=20, callback=stop)
    assert info.value.trace.steps == 7  # step 6 was applied before its callback ran

    class Broken(ModelPlant):
        def apply(self, u, dt):
            if self.t >= 3 * DT - 1e-9:
                raise ValueError("the measurement is NaN")
            return super().apply(u, dt)

    plant = Broken(ocp)
    plant.reset([0.5, 0.0])
    with pytest.raises(ValueError, match="NaN") as info:
        closed_loop(CONTROLLERS["mpc"](ocp), plant, steps=20)
    tr = info.value.trace
    assert tr.steps == 3 and tr.x.shape == (4, 2) and tr.margins.shape[0] == 4
    assert np.all(np.isfinite(tr.margins[:3]))
    assert np.all(np.isnan(tr.margins[3]))  # the last sample's margins were not reached


def test_save_is_checked_before_the_first_step(tmp_path):
    ocp = oscillator()
    plant = ModelPlant(ocp)
    plant.reset([0.5, 0.0])
    ctrl = CONTROLLERS["feedback"](ocp)
    with pytest.raises(ValueError, match="save must end in one of"):
        closed_loop(ctrl, plant, steps=3, save=tmp_path / "t.txt")
    assert plant.t == 0.0  # nothing ran
    tr = closed_loop(ctrl, plant, steps=3, save=tmp_path / "t.csv")
    assert_same(Trace.load(tmp_path / "t.csv"), tr)


def stiff() -> OCP:
    """p'' = -1e6 p - 1e-3 p' + u: CVODES (tol 1e-10) takes 14 ms (measured) for a 0.05 s
    period, nearly all of it inside the integrator."""
    ocp = OCP("stiff")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1)
    ocp.dynamics(ca.vertcat(x[1], -1e6 * x[0] - 1e-3 * x[1] + u))
    ocp.running_cost(ca.sumsqr(x))
    ocp.initial_state()
    ocp.horizon(1.0)
    return ocp


@pytest.mark.parametrize("where", ["solve", "integration"])
def test_ctrl_c_inside_a_solve_or_an_integration_is_a_keyboard_interrupt(where):
    """SIGINT arrives after 0.3 s, while Ipopt (MPC) or CVODES (the plant) is working: Ipopt
    turns it into NonIpopt_Exception_Thrown (a failed step), CVODES into a RuntimeError
    (CV_RHSFUNC_FAIL, which with 'failure' given reads as a diverged plant); closed_loop raises
    KeyboardInterrupt with the steps done instead (both runs would last 5 s and 2.8 s)."""
    if where == "solve":  # measured: a step of 2.4 ms of which 2.3 ms in Ipopt
        ocp = oscillator()
        ctrl, steps = MPC(ocp, "collocation", N=60, dt=DT, max_iter=3000), 2000
    else:  # a policy of 2 us against 14 ms in CVODES
        ocp = stiff()
        ctrl, steps = Feedback(lambda x, t: -x[:1], nx=2, nu=1, dt=DT), 200
    plant = ModelPlant(ocp)
    plant.reset([0.5, 0.0])
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt) as info:
            closed_loop(ctrl, plant, steps=steps, failure=lambda plant: None)
    finally:
        timer.cancel()
    assert isinstance(info.value, Interrupted) and info.value.exit_status == 130
    tr = info.value.trace
    assert 0 < tr.steps < steps / 2 and np.all(tr.success) and not tr.failure.startswith("div")
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored


def test_ctrl_c_in_an_open_loop_solve_is_a_keyboard_interrupt():
    """A prepared solve of 0.9 s on a quiet machine (measured: 328 limited-memory iterations,
    acceptable termination off; slower under load) gets SIGINT after 0.1 s:
    KeyboardInterrupt, not a Solution with Ipopt's NonIpopt_Exception_Thrown."""
    from nmpc.ocp.library import get_problem
    from nmpc.transcription import prepare

    slow = {
        "tol": 1e-14,
        "acceptable_tol": 1e-20,
        "acceptable_iter": 1000,
        "max_iter": 5000,
        "hessian_approximation": "limited-memory",
    }
    prepared = prepare(get_problem("cartpole_swingup"), "multiple_shooting", N=100, options=slow)
    timer = threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(Interrupted):
            prepared.solve()
    finally:
        timer.cancel()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
