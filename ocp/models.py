"""Model library: continuous-time dynamics x' = f(x, u) as CasADi expressions.

Each model is a plain function of CasADi expressions (SX, MX or DM) with its physical
parameters as named keyword arguments in SI units, so it can be used symbolically in an
``OCP``, numerically for simulation, or linearised for LQR. Each model's '*_LABELS' names the
components of its state and control with their units, in the order of its equations, for
'OCP.state' and 'OCP.control': ocp.state(CARTPOLE_LABELS.states).
"""

from __future__ import annotations

from typing import NamedTuple

import casadi as ca


class Labels(NamedTuple):
    """Component names with units ('p [m]') of a model's state and control."""

    states: tuple[str, ...]
    controls: tuple[str, ...]


def _vec(x, n: int, what: str):
    """Check that ``x`` has ``n`` entries and return it as a column."""
    x = ca.vec(x) if hasattr(x, "shape") else ca.vertcat(*x)
    if x.shape[0] != n:
        raise ValueError(f"{what} must have {n} entries, got shape {x.shape}")
    return x


DOUBLE_INTEGRATOR_LABELS = Labels(("x [m]", "v [m/s]"), ("u [m/s^2]",))  # dim = 1


def double_integrator(x, u, dim: int = 1):
    """Double integrator q'' = u in ``dim`` dimensions.

    State ``x = [q (dim), q' (dim)]`` in m and m/s, control ``u`` (dim) in m/s^2.
    Returns ``x' = [q', u]``.
    """
    x = _vec(x, 2 * dim, "double_integrator state")
    u = _vec(u, dim, "double_integrator control")
    return ca.vertcat(x[dim:], u)


CARTPOLE_LABELS = Labels(("p [m]", "theta [rad]", "p' [m/s]", "theta' [rad/s]"), ("F [N]",))


def cartpole(x, u, M: float = 1.0, m: float = 0.1, l: float = 0.5, g: float = 9.81):
    """Cart-pole with a point-mass pole on a massless rod, no friction (benchmarks/PROBLEMS.md P1).

    State ``x = [p, th, pd, thd]``: cart position (m), pole angle (rad, 0 hanging down,
    pi upright) and their rates. Control ``u``: horizontal force on the cart (N).
    ``M`` cart mass (kg), ``m`` pole mass (kg), ``l`` pole length (m), ``g`` gravity (m/s^2).

    With s = sin th, c = cos th, D = M + m s^2:
      pdd  = (u + m l thd^2 s + m g s c) / D
      thdd = -(u c + m l thd^2 s c + (M + m) g s) / (l D)
    """
    x = _vec(x, 4, "cartpole state")
    u = _vec(u, 1, "cartpole control")
    th, pd, thd = x[1], x[2], x[3]
    s, c = ca.sin(th), ca.cos(th)
    D = M + m * s**2
    pdd = (u[0] + m * l * thd**2 * s + m * g * s * c) / D
    thdd = -(u[0] * c + m * l * thd**2 * s * c + (M + m) * g * s) / (l * D)
    return ca.vertcat(pd, thd, pdd, thdd)


BICYCLE_LABELS = Labels(("px [m]", "py [m]", "psi [rad]", "v [m/s]"), ("a [m/s^2]", "delta [rad]"))


def bicycle(x, u, L: float = 0.33):
    """Kinematic bicycle about the rear axle (benchmarks/PROBLEMS.md P3).

    State ``x = [px, py, psi, v]``: rear-axle position (m), yaw (rad), speed (m/s).
    Control ``u = [a, delta]``: acceleration (m/s^2) and front steering angle (rad).
    ``L`` wheelbase (m).

      px' = v cos psi, py' = v sin psi, psi' = v tan(delta) / L, v' = a
    """
    x = _vec(x, 4, "bicycle state")
    u = _vec(u, 2, "bicycle control")
    psi, v = x[2], x[3]
    return ca.vertcat(v * ca.cos(psi), v * ca.sin(psi), v * ca.tan(u[1]) / L, u[0])


QUADROTOR_LABELS = Labels(
    ("px [m]", "py [m]", "pz [m]", "vx [m/s]", "vy [m/s]", "vz [m/s]")
    + ("phi [rad]", "theta [rad]", "psi [rad]", "p [rad/s]", "q [rad/s]", "r [rad/s]"),
    ("f1 [N]", "f2 [N]", "f3 [N]", "f4 [N]"),
)


def quadrotor(
    x,
    u,
    m: float = 0.027,
    arm: float = 0.046,
    J: tuple[float, float, float] = (1.4e-5, 1.4e-5, 2.17e-5),
    kappa: float = 0.006,
    g: float = 9.81,
):
    """3D quadrotor in X configuration with four rotor thrusts (benchmarks/PROBLEMS.md P2).

    State (12) ``x = [px, py, pz, vx, vy, vz, phi, theta, psi, p, q, r]``: world position (m)
    and velocity (m/s), z up; ZYX Euler angles roll, pitch, yaw (rad); body rates (rad/s).
    Control (4) ``u = [f1, f2, f3, f4]``: rotor thrusts (N), rotors in the body frame at
    1 (+d, -d), 2 (-d, -d), 3 (-d, +d), 4 (+d, +d) with d = arm / sqrt(2).
    ``m`` mass (kg), ``arm`` rotor distance from the centre (m), ``J`` principal inertia
    (kg m^2), ``kappa`` yaw torque per unit thrust (m), ``g`` gravity (m/s^2).

      v' = (F/m) R e3 - g e3,  F = sum f_i
      Euler rates from body rates (ZYX), Euler's equations J w' = tau - w x J w with
      tau = (d(-f1 - f2 + f3 + f4), d(-f1 + f2 + f3 - f4), kappa(-f1 + f2 - f3 + f4)).
    """
    x = _vec(x, 12, "quadrotor state")
    u = _vec(u, 4, "quadrotor control")
    Jx, Jy, Jz = J
    d = arm / ca.sqrt(2.0)
    phi, th, psi = x[6], x[7], x[8]
    p, q, r = x[9], x[10], x[11]
    f1, f2, f3, f4 = u[0], u[1], u[2], u[3]
    F = f1 + f2 + f3 + f4
    cphi, sphi = ca.cos(phi), ca.sin(phi)
    cth, sth = ca.cos(th), ca.sin(th)
    cpsi, spsi = ca.cos(psi), ca.sin(psi)
    acc = ca.vertcat(
        (F / m) * (cphi * sth * cpsi + sphi * spsi),
        (F / m) * (cphi * sth * spsi - sphi * cpsi),
        (F / m) * (cphi * cth) - g,
    )
    euler_rates = ca.vertcat(
        p + (q * sphi + r * cphi) * ca.tan(th),
        q * cphi - r * sphi,
        (q * sphi + r * cphi) / cth,
    )
    tx = d * (-f1 - f2 + f3 + f4)
    ty = d * (-f1 + f2 + f3 - f4)
    tz = kappa * (-f1 + f2 - f3 + f4)
    body_acc = ca.vertcat(
        (tx - (Jz - Jy) * q * r) / Jx,
        (ty - (Jx - Jz) * p * r) / Jy,
        (tz - (Jy - Jx) * p * q) / Jz,
    )
    return ca.vertcat(x[3:6], acc, euler_rates, body_acc)


def linear(x, u, A, B):
    """Linear time-invariant system x' = A x + B u."""
    A, B = ca.DM(A), ca.DM(B)
    x = _vec(x, A.shape[0], "linear state")
    u = _vec(u, B.shape[1], "linear control")
    return ca.mtimes(A, x) + ca.mtimes(B, u)
