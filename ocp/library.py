"""Ready-made OCPs for tests, the CLI and the benchmarks (benchmarks/PROBLEMS.md defines P1 to P3).

Each factory returns a fresh ``OCP``; ``ocp.meta`` holds a description, the recommended N
and whatever an independent reference needs (matrices for Riccati, known optima).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from . import models
from .problem import OCP

PROBLEMS: dict[str, Callable[..., OCP]] = {}


def problem(name: str):
    """Register a problem factory under ``name``."""

    def deco(fn: Callable[..., OCP]) -> Callable[..., OCP]:
        PROBLEMS[name] = fn
        return fn

    return deco


def get_problem(name: str, **kwargs) -> OCP:
    """A fresh OCP from the library by name."""
    if name not in PROBLEMS:
        raise ValueError(f"unknown problem {name!r}; choose from {sorted(PROBLEMS)}")
    return PROBLEMS[name](**kwargs)


@problem("cartpole_swingup")
def cartpole_swingup(T: float = 2.0, u_max: float = 20.0, track: float | None = None) -> OCP:
    """P1: minimum-effort swing-up, J = int u^2, from hanging to upright at rest in T."""
    ocp = OCP("cartpole_swingup")
    x = ocp.state(
        "x",
        4,
        lb=[-track if track else -np.inf, -np.inf, -np.inf, -np.inf],
        ub=[track if track else np.inf, np.inf, np.inf, np.inf],
        labels=models.CARTPOLE_LABELS.states,
    )
    u = ocp.control(
        "u", 1, lb=-u_max, ub=u_max, scale=u_max, labels=models.CARTPOLE_LABELS.controls
    )
    ocp.dynamics(models.cartpole(x, u))
    ocp.running_cost(u**2)
    ocp.initial_state([0, 0, 0, 0])
    ocp.final_state([0, np.pi, 0, 0])
    ocp.horizon(T)
    ocp.meta.update(
        description="cart-pole swing-up (benchmarks/PROBLEMS.md P1)",
        N=50,
        reference_cost={"multiple_shooting": 53.6638, "collocation": 53.6628},
    )
    return ocp


@problem("cartpole_mpc")
def cartpole_mpc(
    N: int = 40,
    dt: float = 0.05,
    u_max: float = 20.0,
    track: float = 1.0,
    soft_track: bool = True,
) -> OCP:
    """Cart-pole swing-up and balance by MPC: |u| <= u_max, |p| <= track, x0 a parameter.

    The track limit is a soft constraint with an exact L1 penalty (weight 1e4) by default:
    it holds exactly whenever it can, and a measured state just beyond it (model error,
    disturbance) does not make the problem infeasible.

    L = 10 (1 + cos th) + p^2 + 0.1 (p'^2 + th'^2) + 0.01 u^2 (zero only upright at p = 0,
    invariant to the pole's winding), terminal E = 100 (1 + cos th) + 10 p^2 + p'^2 + th'^2.
    The guess (the pole rotating to upright over the horizon, a push of 1 N) breaks the
    symmetry of the hanging equilibrium, a stationary point of the NLP.
    """
    ocp = OCP("cartpole_mpc")
    T = N * dt
    x = ocp.state(
        "x",
        4,
        guess=lambda t: [0.0, np.pi * min(t / T, 1.0), 0.0, 0.0],
        labels=models.CARTPOLE_LABELS.states,
    )
    u = ocp.control(
        "u", 1, lb=-u_max, ub=u_max, scale=u_max, guess=1.0, labels=models.CARTPOLE_LABELS.controls
    )
    ocp.dynamics(models.cartpole(x, u))
    p, th, pd, thd = x[0], x[1], x[2], x[3]
    ocp.running_cost(10 * (1 + ca.cos(th)) + p**2 + 0.1 * (pd**2 + thd**2) + 0.01 * u**2)
    ocp.terminal_cost(100 * (1 + ca.cos(th)) + 10 * p**2 + pd**2 + thd**2)
    ocp.path_constraint(p, lb=-track, ub=track, soft=soft_track, weight=1e4, name="track")
    ocp.initial_state()
    ocp.horizon(T)
    ocp.meta.update(
        description="cart-pole swing-up by MPC with force and track limits",
        N=N,
        dt=dt,
        x0=np.zeros(4),
        track=track,
        u_max=u_max,
    )
    return ocp


@problem("min_time_double_integrator")
def min_time_double_integrator() -> OCP:
    """Minimum time rest to rest: x'' = u, |u| <= 1, (1, 0) -> (0, 0); T* = 2, switch at 1."""
    ocp = OCP("min_time_double_integrator")
    x = ocp.state(models.DOUBLE_INTEGRATOR_LABELS.states)
    u = ocp.control(models.DOUBLE_INTEGRATOR_LABELS.controls, lb=-1, ub=1)
    ocp.dynamics(models.double_integrator(x, u))
    ocp.initial_state([1.0, 0.0])
    ocp.final_state([0.0, 0.0])
    ocp.minimize_time(lb=0.1, ub=10.0, guess=3.0)
    ocp.meta.update(description="minimum-time double integrator, T* = 2", N=50, T_opt=2.0)
    return ocp


@problem("bryson_denham")
def bryson_denham(limit: float = 1 / 9) -> OCP:
    """Bryson-Denham: min 1/2 int u^2, x'' = u, (x, v): (0, 1) -> (0, -1) in T = 1, x <= l.

    For l <= 1/6 the constraint is active on [3l, 1 - 3l] and J* = 4 / (9 l) (4 for l = 1/9).
    """
    ocp = OCP("bryson_denham")
    x = ocp.state(models.DOUBLE_INTEGRATOR_LABELS.states)
    u = ocp.control(models.DOUBLE_INTEGRATOR_LABELS.controls)
    ocp.dynamics(models.double_integrator(x, u))
    ocp.running_cost(0.5 * u**2)
    ocp.path_constraint(x[0], ub=limit, name="x <= l")
    ocp.initial_state([0.0, 1.0])
    ocp.final_state([0.0, -1.0])
    ocp.horizon(1.0)
    ocp.meta.update(
        description="Bryson-Denham: double integrator under a state constraint",
        N=20,
        J_opt=4 / (9 * limit),
    )
    return ocp


@problem("linear_quadratic")
def linear_quadratic(T: float = 3.0) -> OCP:
    """J = x(T)' Qf x(T) + int x' Q x + u' R u for a damped oscillator x' = A x + B u."""
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    B = np.array([[0.0], [1.0]])
    Q, R, Qf = np.diag([1.0, 0.5]), np.array([[0.2]]), np.diag([5.0, 1.0])
    x0 = np.array([1.0, -0.5])
    ocp = OCP("linear_quadratic")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1)
    ocp.dynamics(models.linear(x, u, A, B))
    ocp.running_cost(ca.bilin(ca.DM(Q), x, x) + ca.bilin(ca.DM(R), u, u))
    ocp.terminal_cost(ca.bilin(ca.DM(Qf), x, x))
    ocp.initial_state(x0)
    ocp.horizon(T)
    ocp.meta.update(
        description="linear-quadratic regulator on a finite horizon",
        N=50,
        A=A,
        B=B,
        Q=Q,
        R=R,
        Qf=Qf,
        x0=x0,
        T=T,
    )
    return ocp


@problem("quadrotor_point_to_point")
def quadrotor_point_to_point(T: float = 2.0, target=(1.0, 1.0, 1.0)) -> OCP:
    """Crazyflie from rest at the origin to rest at ``target`` in T, minimum thrust deviation."""
    m, g = 0.027, 9.81
    uref = m * g / 4
    ocp = OCP("quadrotor_point_to_point")
    x = ocp.state(
        "x",
        12,
        scale=[1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 5, 5, 5],
        labels=models.QUADROTOR_LABELS.states,
    )
    u = ocp.control(
        "f", 4, lb=0.0, ub=0.15, scale=0.05, guess=uref, labels=models.QUADROTOR_LABELS.controls
    )
    ocp.dynamics(models.quadrotor(x, u, m=m, g=g))
    du = u - uref
    ocp.running_cost(1000 * ca.dot(du, du) + 0.1 * ca.dot(x[9:12], x[9:12]))
    ocp.initial_state(np.zeros(12))
    ocp.final_state(np.r_[target, np.zeros(9)])
    ocp.horizon(T)
    ocp.meta.update(description="quadrotor point to point with thrust limits", N=40)
    return ocp


def circle_reference(R: float = 2.0, V: float = 1.5, L: float = 0.33):
    """xr(t) = [R cos wt, R sin wt, wt + pi/2, V], w = V / R, and ur = [0, atan(L / R)]."""
    w = V / R

    def xr(t):
        t = np.asarray(t, float)
        return np.stack(
            [R * np.cos(w * t), R * np.sin(w * t), w * t + np.pi / 2, np.full_like(t, V)], axis=-1
        )

    return xr, np.array([0.0, np.arctan(L / R)])


@problem("car_path_following")
def car_path_following(T: float = 4.0, R: float = 2.0, V: float = 1.5, L: float = 0.33) -> OCP:
    """Kinematic bicycle tracking the P3 circle from a start off the path."""
    ocp = car_circle(N=None, R=R, V=V, L=L, horizon=T, parametric_x0=False)
    ocp.name = "car_path_following"
    ocp.initial_state([R - 0.3, 0.0, np.pi / 2, 0.0])
    ocp.meta.update(description="kinematic car tracking a circle from an offset start", N=40)
    return ocp


@problem("car_circle")
def car_circle(
    N: int | None = 20,
    dt: float = 0.05,
    R: float = 2.0,
    V: float = 1.5,
    L: float = 0.33,
    horizon: float | None = None,
    parametric_x0: bool = True,
) -> OCP:
    """P3 per-step OCP: sum_k l(x_k, u_k, xr(t_k)) + (x_N - xr)' P (x_N - xr), with
    l = (x - xr)' Q (x - xr) + (u - ur)' R (u - ur), Q = diag(10, 10, 1, 1), R = diag(0.1, 1),
    P = Q (a stage cost at the nodes, exactly as benchmarks/PROBLEMS.md states it)."""
    xr_fn, ur = circle_reference(R, V, L)
    ocp = OCP("car_circle")
    x = ocp.state("x", 4, guess=xr_fn, labels=models.BICYCLE_LABELS.states)
    u = ocp.control(
        "u", 2, lb=[-3.0, -0.5], ub=[3.0, 0.5], guess=ur, labels=models.BICYCLE_LABELS.controls
    )
    xr = ocp.reference("xr", xr_fn)
    ocp.dynamics(models.bicycle(x, u, L=L))
    Q, Ru = ca.DM(np.diag([10.0, 10.0, 1.0, 1.0])), ca.DM(np.diag([0.1, 1.0]))
    ocp.stage_cost(ca.bilin(Q, x - xr, x - xr) + ca.bilin(Ru, u - ur, u - ur))
    ocp.terminal_cost(ca.bilin(Q, x - xr, x - xr))
    if parametric_x0:
        ocp.initial_state()
    ocp.horizon(horizon if horizon is not None else N * dt)
    ocp.meta.update(
        description="kinematic car circle tracking (benchmarks/PROBLEMS.md P3)",
        N=N,
        dt=dt,
        xr=xr_fn,
        ur=ur,
        Q=np.diag([10.0, 10, 1, 1]),
        R=np.diag([0.1, 1.0]),
        x0=np.zeros(4),
    )
    return ocp


@problem("quadrotor_hover")
def quadrotor_hover(N: int = 20, dt: float = 0.05, target=(1.0, 1.0, 1.0)) -> OCP:
    """P2 per-step OCP: hover at ``target`` with the stage cost sum_k l(x_k, u_k) and
    terminal cost (x_N - xref)' P (x_N - xref), Q = diag(10 x3, 1 x6, 0.1 x3), R = 1000 I,
    P = Q (exactly as benchmarks/PROBLEMS.md states it)."""
    m, g = 0.027, 9.81
    uref = m * g / 4
    xref = np.r_[target, np.zeros(9)]
    Qd = np.diag([10.0] * 3 + [1.0] * 6 + [0.1] * 3)
    ocp = OCP("quadrotor_hover")
    x = ocp.state("x", 12, labels=models.QUADROTOR_LABELS.states)
    u = ocp.control(
        "f", 4, lb=0.0, ub=0.15, scale=0.05, guess=uref, labels=models.QUADROTOR_LABELS.controls
    )
    ocp.dynamics(models.quadrotor(x, u, m=m, g=g))
    Q, Ru = ca.DM(Qd), ca.DM(1000.0 * np.eye(4))
    ocp.stage_cost(ca.bilin(Q, x - xref, x - xref) + ca.bilin(Ru, u - uref, u - uref))
    ocp.terminal_cost(ca.bilin(Q, x - xref, x - xref))
    ocp.initial_state()
    ocp.horizon(N * dt)
    ocp.meta.update(
        description="quadrotor hover NMPC (benchmarks/PROBLEMS.md P2)",
        N=N,
        dt=dt,
        xref=xref,
        uref=np.full(4, uref),
        Q=Qd,
        R=1000.0 * np.eye(4),
        x0=np.zeros(12),
    )
    return ocp
