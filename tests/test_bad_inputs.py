"""Every public entry point refuses bad input with a named error before any work (issue 14).

The cases are data: one row per (entry point, bad input) with the exception type and a
substring naming the argument. A new entry point adds rows, not code. Rows marked 'cheap'
must fail before anything is transcribed, built or solved: spies on the transcription, on
CasADi's nlpsol and on the built solver's solve raise if they are reached.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nmpc.cli import main
from nmpc.mpc import (
    EKF,
    MHE,
    MPC,
    DelayCompensation,
    Feedback,
    LinearMPC,
    ModelPlant,
    closed_loop,
)
from nmpc.mpc.ilqr import ILQR
from nmpc.mpc.lqr import LQR
from nmpc.mpc.trace import Trace
from nmpc.ocp import OCP
from nmpc.sims.plants import CarPlant
from nmpc.transcription import prepare, solve
from nmpc.transcription.base import Transcription
from nmpc.transcription.nlpsolver import NLPSolver
from nmpc.transcription.solvers import parse_solver_options

NAN, INF = float("nan"), float("inf")


def double_integrator(x0=None, measured: bool = False) -> OCP:
    """x'' = u, |u| <= 1, quadratic cost; x0 a parameter unless given."""
    ocp = OCP("double_integrator")
    x = ocp.state("x", 2)
    u = ocp.control("u", lb=-1, ub=1)
    ocp.dynamics(ca.vertcat(x[1], u))
    ocp.running_cost(ca.sumsqr(x) + u**2)
    ocp.initial_state(x0)
    ocp.horizon(1.0)
    if measured:
        ocp.measurement("p", x[0], std=0.01)
    return ocp


class UsageError(Exception):
    """The command line exited with status 2; the message is what it printed."""


def cli(*argv: str) -> int:
    """Run 'nmpc argv'; a usage or input error (status 2) raises UsageError with stderr."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            status = main(list(argv))
        except SystemExit as exit_:
            status = exit_.code
    if status == 2:
        raise UsageError(err.getvalue())
    return status


@dataclass
class Env:
    """Objects the rows use, built once per module (before the spies are on)."""

    fixed: OCP
    free: OCP
    prepared: object
    mpc: MPC
    plant: ModelPlant
    ekf: EKF
    trace: Trace


@pytest.fixture(scope="module")
def env() -> Env:
    free = double_integrator()
    plant = ModelPlant(free, integrator="rk4")
    plant.reset([1.0, 0.0])
    ekf = EKF(double_integrator(measured=True))
    ekf.reset([1.0, 0.0])
    t = np.linspace(0.0, 1.0, 3)
    trace = Trace(t=t, x=np.zeros((3, 2)), u=np.zeros((2, 1)), ref=np.ones((3, 2)))
    return Env(
        fixed=double_integrator([1.0, 0.0]),
        free=free,
        prepared=prepare(double_integrator([1.0, 0.0]), N=5),
        mpc=MPC(free, N=5, dt=0.1),
        plant=plant,
        ekf=ekf,
        trace=trace,
    )


def fresh_plant(env: Env) -> ModelPlant:
    return ModelPlant(env.free, integrator="rk4")


def declared() -> tuple[OCP, ca.SX, ca.SX]:
    ocp = OCP()
    x = ocp.state("x", 2)
    u = ocp.control("u")
    return ocp, x, u


def dsl(call: Callable[[OCP, ca.SX, ca.SX], object]) -> Callable[[Env], object]:
    """A row on a fresh OCP with a state x (2) and a control u (1) declared."""
    return lambda env: call(*declared())


def compiled_with_t0(value) -> None:
    ocp = double_integrator([1.0, 0.0])
    ocp.t0 = value
    ocp.compile()


LINEAR = dict(A=[[1.0, 0.1], [0.0, 1.0]], B=[[0.0], [0.1]], Q=np.eye(2), R=np.eye(1))

Row = tuple[str, Callable[[Env], object], type[Exception], str, bool]


def row(
    id: str, call: Callable[[Env], object], error: type[Exception], name: str, cheap: bool = True
) -> Row:
    """A case: its id, the entry point called with the Env, the exception type, a substring
    naming the argument, and whether it must fail before any transcription, solver build or
    solve."""
    return id, call, error, name, cheap


ROWS: list[Row] = [
    # -- the DSL: declarations -------------------------------------------------------
    row("state name not a string", lambda e: OCP().state(3), TypeError, "variable name"),
    row("state size a string", lambda e: OCP().state("x", "2"), TypeError, "x size"),
    row("state size a bool", lambda e: OCP().state("x", True), TypeError, "x size"),
    row("state size zero", lambda e: OCP().state("x", 0), ValueError, "x size"),
    row("state size 2.0", lambda e: OCP().state("x", 2.0), TypeError, "x size"),
    row("state lb a string", lambda e: OCP().state("x", lb="abc"), TypeError, "x lb"),
    row("state lb bools", lambda e: OCP().state("x", 2, lb=[True, 0]), TypeError, "x lb"),
    row("state lb wrong shape", lambda e: OCP().state("x", 2, lb=[0, 0, 0]), ValueError, "x lb"),
    row("state lb NaN", lambda e: OCP().state("x", lb=NAN), ValueError, "x lb"),
    row("state lb +inf", lambda e: OCP().state("x", lb=INF), ValueError, "x lb"),
    row("state ub -inf", lambda e: OCP().state("x", ub=-INF), ValueError, "x ub"),
    row("state lb > ub", lambda e: OCP().state("x", lb=1, ub=0), ValueError, "x[0]"),
    row(
        "control lb > ub",
        lambda e: OCP().control("u", 2, lb=[0, 2], ub=[1, 1]),
        ValueError,
        r"infeasible bounds on u[1]: lb = 2.0 > ub = 1.0",
    ),
    row("state scale negative", lambda e: OCP().state("x", scale=-1), ValueError, "x scale"),
    row("state scale inf", lambda e: OCP().state("x", scale=INF), ValueError, "x scale"),
    row(
        "state guess_in unknown",
        lambda e: OCP().state("x", guess_in="s"),
        ValueError,
        "guess_in",
    ),
    row(
        "parameter value text",
        lambda e: OCP().parameter("k", value="a"),
        TypeError,
        "parameter k",
    ),
    row("reference size bool", lambda e: OCP().reference("r", np.sin, True), TypeError, "size"),
    row(
        "reference samples of the wrong shape",
        lambda e: OCP().reference("r", (np.linspace(0, 1, 5), np.zeros(3))),
        ValueError,
        "5 times but values of shape (3,)",
    ),
    row(
        "reference samples of the wrong size",
        lambda e: OCP().reference("r", (np.linspace(0, 1, 5), np.zeros((5, 2))), 1),
        ValueError,
        "declared size 1",
    ),
    row(
        "reference samples NaN",
        lambda e: OCP().reference("r", ([0.0, 1.0], [NAN, 1.0])),
        ValueError,
        "sampled reference values",
    ),
    row("reference a string", lambda e: OCP().reference("r", "abc"), TypeError, "reference"),
    # -- the DSL: problem functions, time, initial state -----------------------------------
    row("dynamics a string", dsl(lambda o, x, u: o.dynamics("x[1], u")), TypeError, "dynamics"),
    row("cost an MX", dsl(lambda o, x, u: o.running_cost(ca.MX.sym("z"))), TypeError, "MX"),
    row("horizon a string", lambda e: OCP().horizon("2"), TypeError, "horizon"),
    row("horizon a bool", lambda e: OCP().horizon(True), TypeError, "horizon"),
    row("horizon zero", lambda e: OCP().horizon(0), ValueError, "horizon"),
    row("horizon negative", lambda e: OCP().horizon(-1.0), ValueError, "horizon"),
    row("horizon NaN", lambda e: OCP().horizon(NAN), ValueError, "horizon"),
    row("horizon inf", lambda e: OCP().horizon(INF), ValueError, "horizon"),
    row("free time lb zero", lambda e: OCP().free_time(0.0), ValueError, "free time lb"),
    row("free time lb > ub", lambda e: OCP().free_time(3.0, 1.0), ValueError, "0 < lb <= ub"),
    row("free time lb text", lambda e: OCP().free_time("1"), TypeError, "free time lb"),
    row(
        "free time guess NaN",
        lambda e: OCP().free_time(1, 2, NAN),
        ValueError,
        "free time guess",
    ),
    row(
        "minimize_time ub NaN",
        lambda e: OCP().minimize_time(ub=NAN),
        ValueError,
        "free time ub",
    ),
    row(
        "initial state a string",
        dsl(lambda o, x, u: o.initial_state("abc")),
        TypeError,
        "initial state",
    ),
    row(
        "initial state wrong shape",
        dsl(lambda o, x, u: o.initial_state([1, 2, 3])),
        ValueError,
        "initial state must have 2 entries, got 3",
    ),
    row(
        "initial state inf",
        dsl(lambda o, x, u: o.initial_state([INF, 0])),
        ValueError,
        "initial",
    ),
    row(
        "initial state NaN",
        dsl(lambda o, x, u: o.initial_state([0, NAN])),
        ValueError,
        "initial",
    ),
    row(
        "initial state bools",
        dsl(lambda o, x, u: o.initial_state([True, 0])),
        TypeError,
        "initial",
    ),
    row("ocp.t0 NaN", lambda e: compiled_with_t0(NAN), ValueError, "t0"),
    row("ocp.t0 a string", lambda e: compiled_with_t0("0"), TypeError, "t0"),
    row(
        "final state wrong shape",
        dsl(lambda o, x, u: o.final_state([1, 2, 3])),
        ValueError,
        "final state must have 2 entries",
    ),
    row(
        "final state inf",
        dsl(lambda o, x, u: o.final_state([INF, 0])),
        ValueError,
        "final state",
    ),
    # -- the DSL: constraints and soft weights -----------------------------------------------
    row(
        "soft weight NaN",
        dsl(lambda o, x, u: o.path_constraint(u, soft=True, weight=NAN)),
        ValueError,
        "weight",
    ),
    row(
        "soft weight negative",
        dsl(lambda o, x, u: o.path_constraint(u, soft=True, weight=-1.0)),
        ValueError,
        "weight",
    ),
    row(
        "soft weight zero",
        dsl(lambda o, x, u: o.path_constraint(u, soft=True, weight=0)),
        ValueError,
        "weight",
    ),
    row(
        "soft weight a bool",
        dsl(lambda o, x, u: o.path_constraint(u, soft=True, weight=True)),
        TypeError,
        "weight",
    ),
    row("soft a number", dsl(lambda o, x, u: o.path_constraint(u, soft=1)), TypeError, "soft"),
    row(
        "path constraint lb +inf",
        dsl(lambda o, x, u: o.path_constraint(u, lb=INF, ub=INF)),
        ValueError,
        "path constraint 0 lb",
    ),
    row(
        "path constraint ub -inf",
        dsl(lambda o, x, u: o.path_constraint(u, ub=-INF)),
        ValueError,
        "path constraint 0 ub",
    ),
    row(
        "path constraint lb NaN",
        dsl(lambda o, x, u: o.path_constraint(x, lb=[0, NAN], ub=1)),
        ValueError,
        "path constraint 0 lb",
    ),
    row(
        "path constraint lb > ub",
        dsl(lambda o, x, u: o.path_constraint(u, lb=1, ub=0)),
        ValueError,
        "path constraint 0",
    ),
    row(
        "final constraint ub -inf",
        dsl(lambda o, x, u: o.final_constraint(x[0], ub=-INF)),
        ValueError,
        "final constraint ub",
    ),
    row(
        "measurement std negative",
        dsl(lambda o, x, u: o.measurement("y", x[0], std=-1)),
        ValueError,
        "measurement y",
    ),
    row(
        "measurement std NaN",
        dsl(lambda o, x, u: o.measurement("y", x[0], std=NAN)),
        ValueError,
        "measurement y std",
    ),
    # -- solve and the prepared solver ---------------------------------------------------------
    row("solve not an OCP", lambda e: solve("ocp"), TypeError, "OCP"),
    row("solve N a bool", lambda e: solve(e.fixed, N=True), TypeError, "N"),
    row("solve N zero", lambda e: solve(e.fixed, N=0), ValueError, "N must be a positive"),
    row("solve N 2.5", lambda e: solve(e.fixed, N=2.5), TypeError, "N"),
    row("solve N a string", lambda e: solve(e.fixed, N="10"), TypeError, "N"),
    row("solve guess a string", lambda e: solve(e.fixed, guess="abc"), TypeError, "guess"),
    row("solve guess_in", lambda e: solve(e.fixed, guess_in="s"), ValueError, "guess_in"),
    row("solve t0 NaN", lambda e: solve(e.fixed, t0=NAN), ValueError, "t0"),
    row("solve t0 a string", lambda e: solve(e.fixed, t0="0"), TypeError, "t0"),
    row("solve x0 NaN", lambda e: solve(e.free, x0=[NAN, 0]), ValueError, "x0"),
    row("solve x0 inf", lambda e: solve(e.free, x0=[INF, 0]), ValueError, "x0"),
    row("solve x0 a string", lambda e: solve(e.free, x0="ab"), TypeError, "x0"),
    row(
        "solve x0 of a fixed OCP",
        lambda e: solve(e.fixed, x0=[0, 0]),
        ValueError,
        "fixes its initial",
    ),
    row("solve no x0 for a free OCP", lambda e: solve(e.free), ValueError, "pass x0"),
    row(
        "solve x0 wrong shape", lambda e: solve(e.free, x0=[0, 0, 0]), ValueError, "x0 must have 2"
    ),
    row("solve params a list", lambda e: solve(e.fixed, params=[1]), TypeError, "params"),
    row("solve compiled 1", lambda e: solve(e.fixed, compiled=1), TypeError, "compiled"),
    row("solve options a list", lambda e: solve(e.fixed, options=[1]), TypeError, "options"),
    row("solve option unknown", lambda e: solve(e.fixed, options={"foo": 1}), ValueError, "foo"),
    row(
        "solve max_iter a string",
        lambda e: solve(e.fixed, options={"max_iter": "abc"}),
        TypeError,
        "max_iter",
    ),
    row(
        "solve max_iter a bool",
        lambda e: solve(e.fixed, options={"max_iter": True}),
        TypeError,
        "max_iter",
    ),
    row(
        "solve string option out of its values",
        lambda e: solve(e.fixed, options={"mu_strategy": "adaptiv"}),
        ValueError,
        "did you mean 'adaptive'",
    ),
    row(
        "solve option out of its range",
        lambda e: solve(e.fixed, options={"max_iter": -1}),
        ValueError,
        "'max_iter' must satisfy 0 <= max_iter, got -1",
    ),
    row(
        "solve prefixed option out of its range",
        lambda e: solve(e.fixed, options={"ipopt.tol": 0.0}),
        ValueError,
        "'tol' must satisfy 0 < tol",
    ),
    row("solve spec option", lambda e: solve(e.fixed, solver="ipopt:foo=1"), ValueError, "foo"),
    row("solve unknown solver", lambda e: solve(e.fixed, solver="ipopd"), ValueError, "ipopd"),
    row("solve unknown method", lambda e: solve(e.fixed, "rk45"), ValueError, "'rk45'"),
    row(
        "solve unknown method option",
        lambda e: solve(e.fixed, "collocation", degrees=3),
        TypeError,
        "degrees",
    ),
    row(
        "solve method option out of range",
        lambda e: solve(e.fixed, "collocation", degree=12),
        ValueError,
        "degree must be an integer from 1 to 9",
    ),
    row("prepare N zero", lambda e: prepare(e.fixed, N=0), ValueError, "N"),
    row("prepared guess a string", lambda e: e.prepared.solve(guess="abc"), TypeError, "guess"),
    row("prepared t0 NaN", lambda e: e.prepared.solve(t0=NAN), ValueError, "t0"),
    row("prepared t0 a string", lambda e: e.prepared.solve(t0="now"), TypeError, "t0"),
    # -- MPC ------------------------------------------------------------------------------------
    row("MPC not an OCP", lambda e: MPC("ocp"), TypeError, "ocp"),
    row("MPC N a bool", lambda e: MPC(e.free, N=True), TypeError, "N"),
    row("MPC N zero", lambda e: MPC(e.free, N=0), ValueError, "N"),
    row("MPC dt zero", lambda e: MPC(e.free, N=5, dt=0.0), ValueError, "dt"),
    row("MPC dt NaN", lambda e: MPC(e.free, N=5, dt=NAN), ValueError, "dt"),
    row("MPC dt a string", lambda e: MPC(e.free, N=5, dt="0.1"), TypeError, "dt"),
    row("MPC max_iter -1", lambda e: MPC(e.free, N=5, max_iter=-1), ValueError, "max_iter"),
    row("MPC max_iter text", lambda e: MPC(e.free, N=5, max_iter="abc"), TypeError, "max_iter"),
    row("MPC max_iter a bool", lambda e: MPC(e.free, N=5, max_iter=True), TypeError, "max_iter"),
    row("MPC max_iter 2.5", lambda e: MPC(e.free, N=5, max_iter=2.5), TypeError, "max_iter"),
    row("MPC max_time -1", lambda e: MPC(e.free, N=5, max_time=-1), ValueError, "max_time"),
    row("MPC max_time NaN", lambda e: MPC(e.free, N=5, max_time=NAN), ValueError, "max_time"),
    row("MPC max_time zero", lambda e: MPC(e.free, N=5, max_time=0), ValueError, "max_time"),
    row("MPC option unknown", lambda e: MPC(e.free, N=5, options={"foo": 1}), ValueError, "foo"),
    row("MPC spec option", lambda e: MPC(e.free, N=5, solver="ipopt:foo=1"), ValueError, "foo"),
    row("MPC warm_start 1", lambda e: MPC(e.free, N=5, warm_start=1), TypeError, "warm_start"),
    row("MPC compiled 1", lambda e: MPC(e.free, N=5, compiled=1), TypeError, "compiled"),
    row(
        "MPC terminal_set -1",
        lambda e: MPC(e.free, N=5, terminal_set=-1.0),
        ValueError,
        "terminal",
    ),
    row("MPC params a list", lambda e: MPC(e.free, N=5, params=[1]), TypeError, "params"),
    row("MPC fixed x0", lambda e: MPC(e.fixed, N=5), ValueError, "initial state"),
    row("step t None", lambda e: e.mpc.step(np.zeros(2), t=None), TypeError, "t must be"),
    row("step t NaN", lambda e: e.mpc.step(np.zeros(2), t=NAN), ValueError, "t must be"),
    row("step t inf", lambda e: e.mpc.step(np.zeros(2), t=INF), ValueError, "t must be"),
    row("step t a string", lambda e: e.mpc.step(np.zeros(2), t="0"), TypeError, "t must be"),
    row("step params a list", lambda e: e.mpc.step(np.zeros(2), 0.0, [1]), TypeError, "params"),
    row("step x NaN", lambda e: e.mpc.step([NAN, 0.0]), ValueError, "measured state"),
    row("step x wrong shape", lambda e: e.mpc.step([0.0, 0, 0]), ValueError, "measured state"),
    row("step x a string", lambda e: e.mpc.step("ab"), TypeError, "measured state"),
    row("Feedback dt zero", lambda e: Feedback(lambda x, t: x[:1], 2, 1, 0.0), ValueError, "dt"),
    row("Feedback policy", lambda e: Feedback("policy", 2, 1, 0.1), TypeError, "policy"),
    row(
        "Feedback step t NaN",
        lambda e: Feedback(lambda x, t: x[:1], 2, 1, 0.1).step(np.zeros(2), NAN),
        ValueError,
        "t must be",
    ),
    row(
        "delayed step t NaN",
        lambda e: DelayCompensation(e.mpc, e.free, 1).step(np.zeros(2), t=NAN),
        ValueError,
        "t must be",
    ),
    # -- LQR, iLQR, linear MPC ------------------------------------------------------------------
    row(
        "LQR dt zero",
        lambda e: LQR.from_ocp(e.free, ([0, 0], [0]), dt=0.0),
        ValueError,
        "dt",
    ),
    row(
        "LQR kind unknown",
        lambda e: LQR.from_ocp(e.free, ([0, 0], [0]), dt=0.1, kind="discret"),
        ValueError,
        "did you mean 'discrete'",
    ),
    row("LQR target a string", lambda e: LQR.from_ocp(e.free, "ab", 0.1), TypeError, "target"),
    row(
        "LQR target NaN",
        lambda e: LQR.from_ocp(e.free, ([NAN, 0], [0]), dt=0.1),
        ValueError,
        "target state",
    ),
    row("LQR gain a string", lambda e: LQR("K", [0], [0], 0.1), TypeError, "K"),
    row("LQR x_ref size", lambda e: LQR(np.ones((1, 2)), [0], [0], 0.1), ValueError, "x_ref"),
    row("LQR dt negative", lambda e: LQR(np.ones((1, 2)), [0, 0], [0], -1), ValueError, "dt"),
    row("ILQR N zero", lambda e: ILQR(e.free, N=0), ValueError, "N"),
    row("ILQR dt NaN", lambda e: ILQR(e.free, dt=NAN), ValueError, "dt"),
    row("ILQR max_iter zero", lambda e: ILQR(e.free, max_iter=0), ValueError, "max_iter"),
    row("ILQR tol negative", lambda e: ILQR(e.free, tol=-1.0), ValueError, "tol"),
    row("ILQR mu NaN", lambda e: ILQR(e.free, mu=NAN), ValueError, "mu"),
    row("ILQR compiled 1", lambda e: ILQR(e.free, compiled=1), TypeError, "compiled"),
    row("ILQR substeps zero", lambda e: ILQR(e.free, substeps=0), ValueError, "substeps"),
    row("LinearMPC N a bool", lambda e: LinearMPC(**LINEAR, N=True), TypeError, "N"),
    row("LinearMPC dt NaN", lambda e: LinearMPC(**LINEAR, N=5, dt=NAN), ValueError, "dt"),
    row("LinearMPC u_lb +inf", lambda e: LinearMPC(**LINEAR, N=5, u_lb=INF), ValueError, "u lb"),
    row("LinearMPC soft 1", lambda e: LinearMPC(**LINEAR, N=5, soft=1), TypeError, "soft"),
    # -- estimators -----------------------------------------------------------------------------
    row(
        "EKF substeps zero",
        lambda e: EKF(double_integrator(measured=True), substeps=0),
        ValueError,
        "substeps",
    ),
    row(
        "EKF process_std wrong shape",
        lambda e: EKF(double_integrator(measured=True), process_std=[1, 2, 3]),
        ValueError,
        "process_std",
    ),
    row(
        "EKF process_std a string",
        lambda e: EKF(double_integrator(measured=True), process_std="big"),
        TypeError,
        "process_std",
    ),
    row("EKF reset x0 NaN", lambda e: e.ekf.reset([NAN, 0]), ValueError, "x0"),
    row("EKF reset t0 NaN", lambda e: e.ekf.reset([0, 0], t0=NAN), ValueError, "t0"),
    row("EKF update t NaN", lambda e: e.ekf.update([0.0], [0.0], NAN), ValueError, "t must be"),
    row(
        "EKF update y NaN",
        lambda e: e.ekf.update([NAN], [0.0], 0.1),
        ValueError,
        "measurement y",
    ),
    row(
        "MHE dt zero",
        lambda e: MHE(double_integrator(measured=True), dt=0.0),
        ValueError,
        "dt",
    ),
    row(
        "MHE window a bool",
        lambda e: MHE(double_integrator(measured=True), dt=0.1, window=True),
        TypeError,
        "window",
    ),
    row(
        "MHE option unknown",
        lambda e: MHE(double_integrator(measured=True), dt=0.1, options={"foo": 1}),
        ValueError,
        "foo",
    ),
    # -- closed_loop ----------------------------------------------------------------------------
    row(
        "loop duration NaN",
        lambda e: closed_loop(e.mpc, e.plant, duration=NAN),
        ValueError,
        "dur",
    ),
    row(
        "loop duration < 0",
        lambda e: closed_loop(e.mpc, e.plant, duration=-1),
        ValueError,
        "dur",
    ),
    row("loop steps 2.5", lambda e: closed_loop(e.mpc, e.plant, steps=2.5), TypeError, "steps"),
    row(
        "loop steps a bool",
        lambda e: closed_loop(e.mpc, e.plant, steps=True),
        TypeError,
        "steps",
    ),
    row("loop steps zero", lambda e: closed_loop(e.mpc, e.plant, steps=0), ValueError, "steps"),
    row("loop dt zero", lambda e: closed_loop(e.mpc, e.plant, steps=1, dt=0), ValueError, "dt"),
    row(
        "loop steps and duration",
        lambda e: closed_loop(e.mpc, e.plant, steps=2, duration=1.0),
        ValueError,
        "steps or duration",
    ),
    row(
        "loop reference a string",
        lambda e: closed_loop(e.mpc, e.plant, steps=1, reference="ab"),
        TypeError,
        "reference",
    ),
    row(
        "loop controller",
        lambda e: closed_loop("mpc", e.plant, steps=1),
        TypeError,
        "controller",
    ),
    row("loop plant", lambda e: closed_loop(e.mpc, "plant", steps=1), TypeError, "plant"),
    row(
        "loop reference of the wrong shape",
        lambda e: closed_loop(e.mpc, e.plant, steps=1, reference=lambda t: np.zeros(len(t))),
        ValueError,
        "reference(t) must return shape",
        cheap=False,
    ),
    row(
        "loop plant never reset",
        lambda e: closed_loop(e.mpc, fresh_plant(e), steps=1),
        ValueError,
        "reset",
    ),
    # -- plants ---------------------------------------------------------------------------------
    row("plant dt negative", lambda e: e.plant.apply([0.0], dt=-0.05), ValueError, "dt"),
    row("plant dt zero", lambda e: e.plant.apply([0.0], dt=0.0), ValueError, "dt"),
    row("plant dt NaN", lambda e: e.plant.apply([0.0], dt=NAN), ValueError, "dt"),
    row("plant u NaN", lambda e: e.plant.apply([NAN], dt=0.05), ValueError, "control"),
    row("plant never reset", lambda e: fresh_plant(e).apply([0.0], 0.05), ValueError, "reset"),
    row("plant state unset", lambda e: fresh_plant(e).state, ValueError, "reset"),
    row(
        "plant reset x0 inf",
        lambda e: fresh_plant(e).reset([INF, 0]),
        ValueError,
        "plant state",
    ),
    row("plant reset t0 NaN", lambda e: fresh_plant(e).reset([0, 0], NAN), ValueError, "t0"),
    row(
        "plant integrator unknown",
        lambda e: ModelPlant(e.free, integrator="rk5"),
        ValueError,
        "integrator",
    ),
    row("plant substeps zero", lambda e: ModelPlant(e.free, substeps=0), ValueError, "substeps"),
    row(
        "plant noise negative",
        lambda e: ModelPlant(e.free, noise_std=-1),
        ValueError,
        "noise_std",
    ),
    row("car dt negative", lambda e: CarPlant().apply([0.0, 0.0], -0.02), ValueError, "dt"),
    row("car dt a string", lambda e: CarPlant().apply([0.0, 0.0], "0.02"), TypeError, "dt"),
    row("car control text", lambda e: CarPlant().apply(["a", 0], 0.02), TypeError, "control"),
    row("car reset t0 NaN", lambda e: CarPlant().reset(np.zeros(4), NAN), ValueError, "t0"),
    row("car delay 1.5", lambda e: CarPlant(delay=1.5), TypeError, "delay"),
    row("car delay a bool", lambda e: CarPlant(delay=True), TypeError, "delay"),
    row("car timestep zero", lambda e: CarPlant(timestep=0.0), ValueError, "timestep"),
    row("car integrator", lambda e: CarPlant(integrator="rk5"), ValueError, "did you mean 'rk4'"),
    row("car noise negative", lambda e: CarPlant(noise_std=-0.1), ValueError, "noise_std"),
    # -- Trace ----------------------------------------------------------------------------------
    row("rmse start NaN", lambda e: e.trace.tracking_rmse(start=NAN), ValueError, "start"),
    row("rmse start text", lambda e: e.trace.tracking_rmse(start="0"), TypeError, "start"),
    row("rmse components", lambda e: e.trace.tracking_rmse("ab"), TypeError, "components"),
    row("rmse component 5", lambda e: e.trace.tracking_rmse([5]), ValueError, "components"),
    row("rmse component bool", lambda e: e.trace.tracking_rmse([True]), TypeError, "components"),
    row(
        "rmse 1-D reference",
        lambda e: Trace(
            t=np.zeros(3), x=np.zeros((3, 2)), u=np.zeros((2, 1)), ref=np.zeros(3)
        ).tracking_rmse(),
        ValueError,
        "reference has shape (3,); it must be (3, m)",
    ),
    # -- the command line -----------------------------------------------------------------------
    row("solve unknown problem", lambda e: cli("solve", "nosuch"), UsageError, "'nosuch'"),
    row(
        "solve --method unknown",
        lambda e: cli("solve", "linear_quadratic", "--method", "rk45"),
        UsageError,
        "unknown transcription 'rk45'",
    ),
    row("sim unknown scenario", lambda e: cli("sim", "car", "--scenario", "x"), UsageError, "'x'"),
    row(
        "sim unknown estimator",
        lambda e: cli("sim", "car", "--estimator", "ukf"),
        UsageError,
        "--estimator",
    ),
    row(
        "sim unknown measurement",
        lambda e: cli("sim", "car", "--measure", "altitude"),
        UsageError,
        "unknown measurement 'altitude'",
    ),
    row("sim unknown solver", lambda e: cli("sim", "car", "--solver", "ipopd"), UsageError, "ipop"),
    row(
        "bench unknown problem",
        lambda e: cli("bench", "--problems", "nosuch"),
        UsageError,
        "['nosuch']",
    ),
    row("solve -N 0", lambda e: cli("solve", "linear_quadratic", "-N", "0"), UsageError, "-N"),
    row("solve -N -5", lambda e: cli("solve", "linear_quadratic", "-N", "-5"), UsageError, "-N"),
    row(
        "solve -N 2.5",
        lambda e: cli("solve", "linear_quadratic", "-N", "2.5"),
        UsageError,
        "-N",
    ),
    row(
        "solve -N abc",
        lambda e: cli("solve", "linear_quadratic", "-N", "abc"),
        UsageError,
        "-N",
    ),
    row(
        "solve --solver-option unknown",
        lambda e: cli("solve", "linear_quadratic", "--solver-option", "foo=1"),
        UsageError,
        "'foo'",
    ),
    row(
        "solve --solver-option ill-typed",
        lambda e: cli("solve", "linear_quadratic", "--solver-option", "max_iter=abc"),
        UsageError,
        "'max_iter' must be int",
    ),
    row(
        "solve --solver-option without =",
        lambda e: cli("solve", "linear_quadratic", "--solver-option", "max_iter"),
        UsageError,
        "--solver-option 'max_iter' is not KEY=VALUE",
    ),
    row(
        "sim --duration NaN",
        lambda e: cli("sim", "car", "--duration", "nan"),
        UsageError,
        "--dur",
    ),
    row(
        "sim --duration -1",
        lambda e: cli("sim", "car", "--duration", "-1"),
        UsageError,
        "--dur",
    ),
    row("sim --dt 0", lambda e: cli("sim", "car", "--dt", "0"), UsageError, "--dt"),
    row("sim --dt inf", lambda e: cli("sim", "car", "--dt", "inf"), UsageError, "--dt"),
    row("sim -N 0", lambda e: cli("sim", "car", "-N", "0"), UsageError, "-N/--intervals"),
    row("sim --seed -1", lambda e: cli("sim", "car", "--seed", "-1"), UsageError, "--seed"),
    row("sim --delay 1.5", lambda e: cli("sim", "car", "--delay", "1.5"), UsageError, "--delay"),
    row(
        "sim --friction 0",
        lambda e: cli("sim", "car", "--friction", "0"),
        UsageError,
        "--fric",
    ),
    row(
        "sim --payload NaN",
        lambda e: cli("sim", "car", "--payload", "nan"),
        UsageError,
        "--pay",
    ),
    row(
        "sim --wind NaN",
        lambda e: cli("sim", "car", "--wind", "nan", "0", "0"),
        UsageError,
        "--wind",
    ),
    row(
        "sim --noise inf",
        lambda e: cli("sim", "car", "--noise", "position=inf"),
        UsageError,
        "--noise",
    ),
    row("bench -N 10,0", lambda e: cli("bench", "-N", "10,0"), UsageError, "-N/--intervals"),
    row("bench -N 10,x", lambda e: cli("bench", "-N", "10,x"), UsageError, "-N/--intervals"),
    row("bench --jobs 0", lambda e: cli("bench", "--jobs", "0"), UsageError, "--jobs"),
    row("bench --repeat 0", lambda e: cli("bench", "--repeat", "0"), UsageError, "--repeat"),
    row("bench --period -1", lambda e: cli("bench", "--period", "-1"), UsageError, "--period"),
    row("bench --tol NaN", lambda e: cli("bench", "--tol", "nan"), UsageError, "--tol"),
    row(
        "bench --loop-intervals 0",
        lambda e: cli("bench", "--loop-intervals", "0"),
        UsageError,
        "--loop-intervals",
    ),
    row(
        "bench --solver-option unknown",
        lambda e: cli("bench", "--problems", "linear_quadratic", "--solver-option", "max_itr=3"),
        UsageError,
        "'max_itr'",
    ),
]


@pytest.fixture
def no_work(monkeypatch):
    """Spies that fail a test if an NLP is transcribed, a solver built or a solve called."""

    def refuse(what: str):
        def spy(*args, **kwargs):
            raise AssertionError(f"work was done before the bad input was refused: {what}")

        return spy

    build = ca.nlpsol

    def nlpsol(name, *args, **kwargs):
        if name in ("options", "doc"):  # the one-variable probes that list a solver's options
            return build(name, *args, **kwargs)
        return refuse("an nlpsol build")()

    monkeypatch.setattr(Transcription, "transcribe", refuse("a transcription"))
    monkeypatch.setattr(ca, "nlpsol", nlpsol)
    monkeypatch.setattr(NLPSolver, "solve", refuse("a solve"))


@pytest.mark.parametrize(
    "call, error, name, cheap", [r[1:] for r in ROWS], ids=[r[0] for r in ROWS]
)
def test_a_bad_input_is_refused_with_its_name(env, request, call, error, name, cheap):
    if cheap:
        request.getfixturevalue("no_work")
    with pytest.raises(error) as info:
        call(env)
    assert name in str(info.value)


def test_every_row_is_distinct():
    ids = [r[0] for r in ROWS]
    assert len(ids) == len(set(ids))


# -- must-show 5: unknown solver options name the option and suggest valid ones -----------------
@pytest.mark.parametrize(
    "call",
    [
        lambda ocp: solve(ocp, options={"max_iterr": 5}),
        lambda ocp: solve(ocp, solver="ipopt:max_iterr=5"),
        lambda ocp: MPC(double_integrator(), N=5, options={"max_iterr": 5}),
        lambda ocp: solve(ocp, solver="sqp", options={"max_iterr": 5}),
        lambda ocp: solve(ocp, options={"ipopt.max_iterr": 5}),
    ],
    ids=["solve", "spec", "MPC", "sqp", "prefixed"],
)
def test_an_unknown_option_in_the_api_suggests_valid_ones(call, no_work):
    with pytest.raises(ValueError, match=r"no option 'max_iterr'; did you mean 'max_iter'"):
        call(double_integrator([1.0, 0.0]))


def test_an_unknown_option_on_the_command_line_suggests_valid_ones():
    with pytest.raises(UsageError) as info:
        cli("solve", "linear_quadratic", "--solver-option", "max_iterr=5")
    text = str(info.value)
    assert "--solver-option 'max_iterr=5'" in text
    assert "did you mean 'max_iter'" in text
    assert "Traceback" not in text


def test_command_line_option_values_take_the_option_type():
    parsed = parse_solver_options(
        ["max_iter=50", "tol=1e-8", "mu_strategy=adaptive", "sb=yes", "expand=true"]
    )
    assert parsed == {
        "max_iter": 50,
        "tol": 1e-8,
        "mu_strategy": "adaptive",
        "sb": "yes",
        "expand": True,
    }
    assert type(parsed["max_iter"]) is int and type(parsed["tol"]) is float
    # an Ipopt real option written as an integer is still a float; sqp's max_iter an int
    assert type(parse_solver_options(["tol=1"])["tol"]) is float
    assert parse_solver_options(["max_iter=7"], ["sqp"]) == {"max_iter": 7}
    with pytest.raises(ValueError, match="'expand' must be bool"):
        parse_solver_options(["expand=maybe"])


def test_the_command_line_runs_with_typed_options(capsys):
    # the typed value reaches Ipopt: no iteration allowed, so it stops at the start (status 1)
    status = cli("solve", "linear_quadratic", "-N", "10", "--solver-option", "max_iter=0")
    out = capsys.readouterr().out
    assert status == 1
    assert "Ipopt(max_iter=0)" in out
    assert "Maximum_Iterations_Exceeded (max_iter, FAILED), 0 iterations" in out


# -- ill-posed problems: refused before the solver; a solver that refuses states why ------------
def test_a_solver_that_refuses_its_bounds_keeps_its_whole_message():
    prepared = prepare(double_integrator([1.0, 0.0]), N=5)
    lbx = prepared.solver.buffers["lbx"].copy()
    lbx[3] = np.inf  # past the DSL's checks, straight into the solver's buffers
    prepared.solver.set_bounds(lbw=lbx)
    sol = prepared.solve()
    assert not sol.success and sol.outcome == "error"
    assert "Ill-posed problem detected: LBX[3]" in sol.status
    assert "Ill-posed problem detected: LBX[3]" in sol.message
    assert sol.iterations == 0
    assert "invalid number" not in sol.diagnosis


# -- property-based: the DSL's bound rules -------------------------------------------------------
values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5))


def declare_state(ocp: OCP, n: int, lb, ub) -> tuple[np.ndarray, np.ndarray]:
    ocp.state("x", n, lb=lb, ub=ub)
    return ocp.states[0].lb, ocp.states[0].ub


def declare_path_constraint(ocp: OCP, n: int, lb, ub) -> tuple[np.ndarray, np.ndarray]:
    ocp.path_constraint(ocp.state("z", n), lb=lb, ub=ub)
    return ocp.path[0].lb, ocp.path[0].ub


def declare_final_constraint(ocp: OCP, n: int, lb, ub) -> tuple[np.ndarray, np.ndarray]:
    ocp.final_constraint(ocp.state("z", n), lb=lb, ub=ub)
    return ocp.final[0].lb, ocp.final[0].ub


#: (declaration, its default (lb, ub), the name its errors give)
DECLARATIONS = [
    (declare_state, (-np.inf, np.inf), "x"),
    (declare_path_constraint, (-np.inf, 0.0), "path constraint 0"),
    (declare_final_constraint, (0.0, 0.0), "final constraint"),
]


@pytest.mark.parametrize(
    "declare, default, name", DECLARATIONS, ids=[d[0].__name__ for d in DECLARATIONS]
)
@settings(max_examples=120, deadline=None, derandomize=True, database=None)
@given(
    n=st.integers(1, 4),
    lb=st.one_of(st.none(), values, st.lists(values, min_size=1, max_size=5)),
    ub=st.one_of(st.none(), values, st.lists(values, min_size=1, max_size=5)),
)
def test_bounds_are_accepted_exactly_when_some_value_satisfies_them(
    declare, default, name, n, lb, ub
):
    def as_array(v, fill):
        if v is None:
            return np.full(n, fill)
        a = np.asarray(v, dtype=float).ravel()
        return np.full(n, a[0]) if a.size == 1 else a

    lo, hi = as_array(lb, default[0]), as_array(ub, default[1])
    valid = (
        lo.size == n
        and hi.size == n
        and not np.isnan(lo).any()
        and not np.isnan(hi).any()
        and bool(np.all((lo < np.inf) & (hi > -np.inf) & (lo <= hi)))
    )
    ocp = OCP()
    if valid:
        got_lo, got_hi = declare(ocp, n, lb, ub)
        np.testing.assert_array_equal(got_lo, lo)
        np.testing.assert_array_equal(got_hi, hi)
    else:
        with pytest.raises(ValueError) as info:
            declare(ocp, n, lb, ub)
        assert name in str(info.value)
        assert not ocp.path and not ocp.final and (name != "x" or not ocp.states)


@settings(max_examples=100, deadline=None, derandomize=True, database=None)
@given(x0=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=4))
def test_an_initial_state_is_accepted_exactly_when_finite_of_the_state_size(x0):
    ocp, _, _ = declared()
    a = np.asarray(x0)
    if (a.size in (1, 2)) and np.all(np.isfinite(a)):
        ocp.initial_state(x0)
        np.testing.assert_array_equal(ocp.x0, np.broadcast_to(a, (2,)))
    else:
        with pytest.raises(ValueError, match="initial state"):
            ocp.initial_state(x0)
        assert ocp.x0 is None


def test_a_controller_step_keeps_the_solvers_whole_message():
    mpc = MPC(double_integrator(), N=5, dt=0.1)
    lbx = mpc.solver.buffers["lbx"].copy()
    lbx[4] = np.inf
    mpc.solver.set_bounds(lbw=lbx)
    u = mpc.step(np.array([1.0, 0.0]))
    info = mpc.last
    assert not info.success and info.fallback and info.outcome == "error"
    assert "Ill-posed problem detected: LBX[4]" in info.message
    assert "Ill-posed problem detected: LBX[4]" in info.status
    np.testing.assert_array_equal(u, [0.0])  # no plan yet: the control guess
