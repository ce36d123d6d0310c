"""Closed-loop scenarios for the MuJoCo quadrotor and car: prediction OCP, plant, references.

A scenario builder creates the plant first and reads the prediction model's parameters from its
``MjModel`` (``quadrotor_parameters``, ``car_parameters``), so the OCP and the plant agree on
mass, inertia, geometry and limits by construction. The only differences are the plant's physics
and the deliberate ``Mismatch`` options:

* quadrotor: none beyond MuJoCo's integrator (implicit-fast Euler at 2 ms) against the model's
  exact ODE, unless ``Mismatch`` adds measurement noise, actuation delay, wind or a payload;
* car: the kinematic bicycle against a multibody car with soft tyre contacts (lateral creep and
  slip), steering servos (0.02 s lag, 5 rad/s slew limit), a drive motor with a 0.05 s lag,
  rolling and bearing losses and open-loop acceleration control, plus the ``Mismatch`` options.
  The car OCPs bound the lateral acceleration to stay where the kinematic model holds.

Every OCP has a parameter ``d``: additive disturbances on chosen state derivatives (the
quadrotor's three accelerations, the car's yaw rate and acceleration), zero in the nominal model;
the quadrotor's also has 'k', the gain of its thrust acceleration (1 nominal, m / (m + payload)
with a payload). 'sims.runner''s estimators estimate them as states (offset-free MPC), which
removes for example the car's steady along-track lag caused by its rolling losses. The OCPs
declare what can be measured ('ocp.measurement') with a nominal sensor noise.

References are ``ocp.reference`` signals in state coordinates (with control feed-forward
references), so the trace's tracking error is measured against exactly what the controller
tracks. Builders take ``mismatch``; ``build(vehicle, name)`` looks them up in ``SCENARIOS``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from nmpc.mpc.estimation import block_slices
from nmpc.ocp import models
from nmpc.ocp.problem import OCP, CompiledOCP

from .plants import CarPlant, Disturbance, MujocoPlant, QuadrotorPlant
from .plots import CAR_CONTROLS, CAR_STATES, DRONE_CONTROLS, DRONE_STATES
from .render import Overlay, Polyline, Solid

Signal = Callable[[np.ndarray], np.ndarray]

_QUAD_KEYS = ("m", "arm", "J", "kappa", "g")
REFERENCE_RGBA = (0.1, 0.8, 0.3, 0.8)
_EDGE_RGBA = (0.95, 0.95, 0.95, 1.0)
#: points per reference polyline drawn into videos (every segment is a capsule to render)
_OVERLAY_POINTS = 72


@dataclass(frozen=True)
class Mismatch:
    """Deliberate differences between the MuJoCo plant and the prediction model (off by default).

    'noise': standard deviation of Gaussian measurement noise: a dict {measurement name: std}
    in the measured quantity's units (the OCP's 'ocp.measurement' declarations), or one number
    for every state in its own units (the old, deprecated form). 'delay': actuation delay in
    control periods. 'wind': constant world force (N) on the main
    body. ``payload``: mass (kg) added to the main body. ``friction``: factor on all friction
    coefficients. ``seed``: seed of the measurement noise.
    """

    noise: float | dict = 0.0
    delay: int = 0
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    payload: float = 0.0
    friction: float = 1.0
    seed: int | None = 0

    def plant_options(self) -> dict:
        """Keyword arguments of a ``MujocoPlant``."""
        return {
            "delay": self.delay,
            "noise_std": 0.0 if isinstance(self.noise, dict) else self.noise,
            "rng": self.seed,
            "disturbance": Disturbance(self.wind, self.payload, self.friction),
        }


@dataclass
class Scenario:
    """One closed-loop run: what the controller predicts with and what it drives.

    ``ocp``: the prediction OCP (parametric x0, horizon ``N dt``, parameter ``d`` of the
    disturbances on the states 'disturbed', its measurements); 'plant': the MuJoCo plant,
    to be reset to 'x0'; 'duration', 'dt' (control period), 'N': the defaults of the run;
    ``reference(t)``: the tracked state reference (len(t), nx) for the trace; ``position``: the
    state indices of the position; ``window``: start (s) of the window over which the tracking
    RMSE is reported; ``scenery``: keyword arguments of ``sims.plots.summary_figure`` (track,
    obstacles, gates); ``overlays``: static render overlays (reference path, obstacles);
    ``outcome(t, x)``: the scenario's own checks on the true plant states, as named numbers;
    'velocity': the state indices of the velocity (or speed);
    'failure(x)': the failure conditions on a true plant state, (what, detail) at the first
    one violated (a crash), else None; 'disturbances': the parameters the estimators estimate
    as states; 'process_std', 'disturbance_std': their process noise on the states and on the
    disturbances (derivative units); 'initial_std': their prior std of the start state and of
    the disturbances; 'disturbance_bounds': (lb, ub) of the disturbances (for the MHE).
    """

    vehicle: str
    name: str
    description: str
    ocp: OCP
    plant: MujocoPlant
    x0: np.ndarray
    duration: float
    dt: float
    N: int
    reference: Signal
    position: list[int]
    window: float
    disturbed: list[int]
    scenery: dict = field(default_factory=dict)
    overlays: list[Overlay] = field(default_factory=list)
    outcome: Callable[[np.ndarray, np.ndarray], dict] = lambda t, x: {}
    failure: Callable[[np.ndarray], tuple[str, str] | None] = lambda x: None
    velocity: list[int] = field(default_factory=list)
    disturbances: tuple[str, ...] = ("d",)
    process_std: np.ndarray | None = None
    disturbance_std: float | np.ndarray = 0.1
    initial_std: np.ndarray | None = None
    disturbance_bounds: tuple = (-1.0, 1.0)
    camera: str = "chase"


# -- time warps and shared helpers --------------------------------------------------------------
def _ramp(t: np.ndarray, T: float) -> np.ndarray:
    """Time warp s(t): s = s' = s'' = 0 at t = 0, the speed s' rising as a smoothstep to 1 at
    t = T, then s = t - T / 2."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    u = np.clip(t / T, 0.0, 1.0)
    return np.where(t < T, T * (u**3 - 0.5 * u**4), t - 0.5 * T)


def _derivatives(fn: Signal, t: np.ndarray, h: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivatives of a smooth vectorised signal by central differences."""
    a, b, c = fn(t - h), fn(t), fn(t + h)
    return (c - a) / (2 * h), (c - 2 * b + a) / h**2


def _window(t: np.ndarray, start: float) -> np.ndarray:
    """The samples at t >= start, or all of them if the run ended before ``start``."""
    return t >= (start if start < t[-1] else t[0]) - 1e-9


def _settled(t: np.ndarray, err: np.ndarray, tol: float) -> float:
    """The first time after which ``err`` stays below ``tol`` to the end (inf if never)."""
    outside = np.flatnonzero(err >= tol)
    if outside.size == 0:
        return float(t[0])
    return float(t[outside[-1] + 1]) if outside[-1] + 1 < len(t) else np.inf


def _disturbed(f: ca.SX, d: ca.SX, rows: list[int]) -> ca.SX:
    """``f`` with ``d[i]`` added to row ``rows[i]``."""
    extra = ca.SX.zeros(f.shape[0])
    for i, row in enumerate(rows):
        extra[row] = d[i]
    return f + extra


# -- quadrotor -------------------------------------------------------------------------------
_DRONE_DISTURBED = [3, 4, 5]


def flat_reference(position: Signal, m: float, g: float, yaw: float = 0.0) -> tuple[Signal, Signal]:
    """Quadrotor state and thrust references from a smooth position reference (flatness).

    Velocity and acceleration are differentiated from ``position(t)`` (len(t), 3); the thrust
    direction a + g e3 gives roll and pitch at the constant ``yaw``, their rates the body rates,
    and m |a + g e3| / 4 the feed-forward thrust per rotor (rotor torques neglected).
    """

    def angles(t: np.ndarray) -> np.ndarray:
        _, acc = _derivatives(position, t)
        thrust = acc + np.array([0.0, 0.0, g])
        c, s = np.cos(yaw), np.sin(yaw)
        zb = thrust / np.linalg.norm(thrust, axis=1, keepdims=True)
        zx, zy = c * zb[:, 0] + s * zb[:, 1], -s * zb[:, 0] + c * zb[:, 1]
        return np.column_stack([-np.arcsin(zy), np.arctan2(zx, zb[:, 2])])

    def state(t: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        vel, _ = _derivatives(position, t)
        ang = angles(t)
        rates, _ = _derivatives(angles, t)
        phi = ang[:, 0]
        body = np.column_stack([rates[:, 0], rates[:, 1] * np.cos(phi), -rates[:, 1] * np.sin(phi)])
        return np.column_stack([position(t), vel, ang, np.full(len(t), yaw), body])

    def thrust(t: np.ndarray) -> np.ndarray:
        _, acc = _derivatives(position, np.atleast_1d(np.asarray(t, dtype=float)))
        total = m * np.linalg.norm(acc + np.array([0.0, 0.0, g]), axis=1)
        return np.repeat(total[:, None] / 4.0, 4, axis=1)

    return state, thrust


def _drone_ocp(
    name: str,
    params: dict,
    xr_fn: Signal,
    ur_fn: Signal,
    N: int,
    dt: float,
    q_pos: float = 20.0,
    q_vel: float = 2.0,
    q_att: float = 1.0,
    q_rate: float = 0.05,
    r_thrust: float = 1000.0,
    terminal: float = 5.0,
    tilt: float = 0.7,
) -> tuple[OCP, ca.SX]:
    """The quadrotor tracking OCP: stage cost (x - xr)' Q (x - xr) + r |f - fr|^2 and terminal
    cost ``terminal`` (x - xr)' Q (x - xr), rotor thrusts bounded by the actuator ranges, and
    roll and pitch within +-``tilt`` (rad, soft), far from the Euler angles' singularity."""
    ocp = OCP(name)
    x = ocp.state("x", 12, scale=[1, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 5, 5, 5], labels=DRONE_STATES)
    hover = params["m"] * params["g"] / 4
    u = ocp.control(
        "f",
        4,
        lb=params["u_min"],
        ub=params["u_max"],
        scale=0.05,
        guess=hover,
        labels=DRONE_CONTROLS,
    )
    d = ocp.parameter("d", len(_DRONE_DISTURBED), value=np.zeros(len(_DRONE_DISTURBED)))
    gain = ocp.parameter("k", 1, value=1.0)
    xr = ocp.reference("xr", xr_fn)
    ur = ocp.reference("ur", ur_fn)
    f = models.quadrotor(x, u, **{k: params[k] for k in _QUAD_KEYS})
    g = ca.DM([0.0, 0.0, params["g"]])
    f = ca.vertcat(f[0:3], gain * (f[3:6] + g) - g, f[6:12])  # thrust acceleration times k
    ocp.dynamics(_disturbed(f, d, _DRONE_DISTURBED))
    Q = ca.DM(np.diag([q_pos] * 3 + [q_vel] * 3 + [q_att] * 3 + [q_rate] * 3))
    e = x - xr
    ocp.stage_cost(ca.bilin(Q, e, e) + r_thrust * ca.sumsqr(u - ur / gain))  # thrust / k
    ocp.terminal_cost(terminal * ca.bilin(Q, e, e))
    ocp.path_constraint(x[6:8], lb=-tilt, ub=tilt, soft=True, weight=1e3, name="tilt")
    ocp.measurement("position", x[0:3], std=0.001)
    ocp.measurement("velocity", x[3:6], std=0.01)
    ocp.measurement("attitude", x[6:9], std=0.005)
    ocp.measurement("rates", x[9:12], std=0.02)
    ocp.initial_state()
    ocp.horizon(N * dt)
    return ocp, x


def _drone_plant(mismatch: Mismatch) -> QuadrotorPlant:
    return QuadrotorPlant(**mismatch.plant_options())


#: the drone's flying space: |x|, |y| <= 5 m and z <= 5 m above the floor
_ARENA = 5.0
#: the altitude at which the drone has hit the floor: its hull's half-height 0.01 m plus 1 cm
_FLOOR = 0.02


def _drone_failure(x: np.ndarray) -> tuple[str, str] | None:
    """The drone's failure conditions: on the floor, tilted past 90 degrees, out of the arena."""
    if x[2] <= _FLOOR:
        return "crashed", f"altitude {x[2]:.2f} m"
    tilt = float(np.degrees(np.arccos(np.clip(np.cos(x[6]) * np.cos(x[7]), -1.0, 1.0))))
    if tilt > 90.0:
        return "flipped", f"tilted {tilt:.0f} degrees"
    if max(abs(x[0]), abs(x[1])) > _ARENA or x[2] > _ARENA:
        return "left the arena", (
            f"position ({x[0]:.2f}, {x[1]:.2f}, {x[2]:.2f}) m, outside |x|, |y| <= "
            f"{_ARENA:g} m, z <= {_ARENA:g} m"
        )
    return None


#: the drone scenarios' failure conditions and estimator tuning: process noise std on
#: position (m/s), velocity (m/s^2), attitude (rad/s) and rates (rad/s^2), on the acceleration
#: disturbance d (m/s^3) and the thrust gain k (1/s); prior std of the start state, d and k;
#: bounds on d (a third of g) and k
_DRONE_COMMON = {
    "failure": _drone_failure,
    "velocity": [3, 4, 5],
    "disturbances": ("d", "k"),
    "process_std": np.repeat([0.01, 0.2, 0.02, 0.5], 3),
    "disturbance_std": np.r_[1.0, 1.0, 1.0, 0.1],
    "initial_std": np.r_[np.repeat([0.01, 0.05, 0.02, 0.1], 3), np.full(3, 0.5), 0.1],
    "disturbance_bounds": (np.r_[-3.0, -3.0, -3.0, 0.5], np.r_[3.0, 3.0, 3.0, 2.0]),
}


def _reach_outcome(
    target: np.ndarray, tol: float = 0.05
) -> Callable[[np.ndarray, np.ndarray], dict]:
    """Checks of a set-point run: when the position settles within ``tol`` of ``target``."""

    def outcome(t: np.ndarray, x: np.ndarray) -> dict:
        err = np.linalg.norm(x[:, :3] - target, axis=1)
        t_in = _settled(t, err, tol)
        held = t >= t_in
        return {
            f"settled within {tol * 100:.0f} cm at [s]": t_in,
            "max error after settling [m]": float(err[held].max()) if held.any() else np.inf,
            "final error [m]": float(err[-1]),
        }

    return outcome


def _constant(value: np.ndarray) -> Signal:
    return lambda t: np.tile(value, (len(np.atleast_1d(t)), 1))


def drone_hover(mismatch: Mismatch = Mismatch()) -> Scenario:
    """Recover to a hover at (0, 0, 1) from a start 0.5 m away, tilted, yawed and moving."""
    plant = _drone_plant(mismatch)
    p = plant.params
    target = np.array([0.0, 0.0, 1.0])
    xr = np.r_[target, np.zeros(9)]
    ur = np.full(4, p["m"] * p["g"] / 4)
    N, dt = 20, 0.05
    ocp, _ = _drone_ocp("drone_hover", p, _constant(xr), _constant(ur), N, dt)
    offset = 0.5 * np.array([2.0, -2.0, 1.0]) / 3.0
    x0 = np.r_[target + offset, 0.3, -0.2, 0.0, 0.15, -0.1, 0.5, 0.0, 0.0, 0.0]
    return Scenario(
        "drone",
        "hover",
        "hover-and-recover from a 0.5 m offset, tilted and moving start",
        ocp,
        plant,
        x0,
        4.0,
        dt,
        N,
        _constant(xr),
        [0, 1, 2],
        2.0,
        _DRONE_DISTURBED,
        overlays=[Solid("sphere", tuple(target), (0.05,), (0.1, 0.8, 0.3, 0.35))],
        outcome=_reach_outcome(target),
        **_DRONE_COMMON,
    )


def drone_point(mismatch: Mismatch = Mismatch()) -> Scenario:
    """Point to point, 2.6 m from hover to hover: the rotors run into their thrust limits."""
    plant = _drone_plant(mismatch)
    p = plant.params
    start, goal = np.array([-1.0, -0.75, 0.8]), np.array([1.0, 0.75, 1.4])
    xr = np.r_[goal, np.zeros(9)]
    ur = np.full(4, p["m"] * p["g"] / 4)
    N, dt = 20, 0.05
    ocp, _ = _drone_ocp("drone_point", p, _constant(xr), _constant(ur), N, dt, q_vel=0.5)

    def outcome(t: np.ndarray, x: np.ndarray) -> dict:
        out = _reach_outcome(goal)(t, x)
        out["peak speed [m/s]"] = float(np.max(np.linalg.norm(x[:, 3:6], axis=1)))
        return out

    return Scenario(
        "drone",
        "point",
        "point to point from hover to hover with rotor thrust limits",
        ocp,
        plant,
        np.r_[start, np.zeros(9)],
        4.0,
        dt,
        N,
        _constant(xr),
        [0, 1, 2],
        3.0,
        _DRONE_DISTURBED,
        overlays=[
            Polyline(np.array([start, goal]), REFERENCE_RGBA, 0.004),
            Solid("sphere", tuple(goal), (0.05,), (0.1, 0.8, 0.3, 0.35)),
        ],
        outcome=outcome,
        **_DRONE_COMMON,
    )


def lemniscate(
    A: float = 1.0, period: float = 4.0, height: float = 1.0, ramp: float = 1.5
) -> Signal:
    """Figure-eight p(s) = (A sin ws, A/2 sin 2ws, height), w = 2 pi / period, flown from rest
    with the time warp s(t) that reaches full speed at t = ``ramp``."""
    w = 2 * np.pi / period

    def position(t: np.ndarray) -> np.ndarray:
        s = _ramp(t, ramp)
        return np.column_stack(
            [A * np.sin(w * s), 0.5 * A * np.sin(2 * w * s), np.full(len(s), height)]
        )

    return position


def drone_figure8(mismatch: Mismatch = Mismatch(), period: float = 4.0) -> Scenario:
    """A 2 m x 1 m lemniscate at up to 2.2 m/s and 4.9 m/s^2 (period 4 s); position, velocity,
    attitude and thrust references from flatness; RMSE over two laps after the speed ramp."""
    plant = _drone_plant(mismatch)
    p = plant.params
    ramp = 1.5
    position = lemniscate(period=period, ramp=ramp)
    xr_fn, ur_fn = flat_reference(position, p["m"], p["g"])
    N, dt = 20, 0.05
    ocp, _ = _drone_ocp("drone_figure8", p, xr_fn, ur_fn, N, dt, q_pos=50.0)
    x0 = xr_fn(np.zeros(1))[0]
    path = position(np.linspace(ramp, ramp + period, _OVERLAY_POINTS))
    return Scenario(
        "drone",
        "figure8",
        f"figure-eight 2 m x 1 m, period {period:g} s, tracked at speed",
        ocp,
        plant,
        x0,
        ramp + 2 * period,
        dt,
        N,
        xr_fn,
        [0, 1, 2],
        ramp,
        _DRONE_DISTURBED,
        overlays=[Polyline(path, REFERENCE_RGBA, 0.004)],
        outcome=lambda t, x: {
            "max position error after the ramp [m]": float(
                np.max(
                    np.linalg.norm(x[_window(t, ramp), :3] - position(t[_window(t, ramp)]), axis=1)
                )
            ),
            "peak speed [m/s]": float(np.max(np.linalg.norm(x[:, 3:6], axis=1))),
        },
        **_DRONE_COMMON,
    )


def drone_obstacle(mismatch: Mismatch = Mismatch()) -> Scenario:
    """Fly 3 m along a straight reference through a pillar: a soft nonlinear path constraint
    keeps the centre of mass ``clearance`` outside the pillar's radius."""
    plant = _drone_plant(mismatch)
    p = plant.params
    start, goal = np.array([-1.5, 0.0, 1.0]), np.array([1.5, 0.0, 1.0])
    pillar, radius, clearance = np.array([0.0, 0.06]), 0.25, 0.1

    def position(t: np.ndarray) -> np.ndarray:
        s = np.clip(_ramp(t, 1.5) / 3.5, 0.0, 1.0)
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # rest to rest
        return start + blend[:, None] * (goal - start)

    xr_fn, ur_fn = flat_reference(position, p["m"], p["g"])
    N, dt = 20, 0.05
    ocp, x = _drone_ocp("drone_obstacle", p, xr_fn, ur_fn, N, dt)
    gap = ca.sqrt((x[0] - pillar[0]) ** 2 + (x[1] - pillar[1]) ** 2 + 1e-9)
    ocp.path_constraint(radius + clearance - gap, soft=True, weight=1e4, name="pillar")

    def outcome(t: np.ndarray, x: np.ndarray) -> dict:
        dist = np.hypot(x[:, 0] - pillar[0], x[:, 1] - pillar[1]) - radius
        out = {"min distance to the pillar [m]": float(dist.min())}
        out.update(_reach_outcome(goal)(t, x))
        return out

    return Scenario(
        "drone",
        "obstacle",
        "fly past a pillar (soft nonlinear path constraint)",
        ocp,
        plant,
        np.r_[start, np.zeros(9)],
        7.0,
        dt,
        N,
        xr_fn,
        [0, 1, 2],
        0.0,
        _DRONE_DISTURBED,
        scenery={"obstacles": [{"center": tuple(pillar), "radius": radius, "z": (0.0, 2.0)}]},
        overlays=[
            Polyline(np.array([start, goal]), REFERENCE_RGBA, 0.004),
            Solid("cylinder", (*pillar, 1.0), (radius, 1.0)),
        ],
        outcome=outcome,
        **_DRONE_COMMON,
    )


# -- car ---------------------------------------------------------------------------------------
_CAR_DISTURBED = [2, 3]
#: the car's footprint as two discs on its axis: centres (m ahead of the rear axle) and radius,
#: covering the 0.4 m x 0.24 m body and tyres
_FOOTPRINT = ((0.06, 0.22), 0.165)
#: half the distance between the outer tyre faces (m)
_HALF_WIDTH = 0.12


@dataclass(frozen=True)
class CarPath:
    """A path parameterised by arc length s: ``pose(s)`` -> (x, y, psi, curvature) arrays, psi
    unwrapped; ``length`` of one lap (closed paths) or inf."""

    pose: Callable[[np.ndarray], np.ndarray]
    length: float = np.inf

    def polyline(
        self, s0: float, s1: float, n: int = _OVERLAY_POINTS, offset: float = 0.0
    ) -> np.ndarray:
        """(n, 2) points between arc lengths s0 and s1, ``offset`` m to the left of the path."""
        pose = self.pose(np.linspace(s0, s1, n))
        normal = np.column_stack([-np.sin(pose[:, 2]), np.cos(pose[:, 2])])
        return pose[:, :2] + offset * normal


def circle_path(R: float) -> CarPath:
    """Counter-clockwise circle of radius R about the origin, starting at (R, 0)."""

    def pose(s: np.ndarray) -> np.ndarray:
        a = np.atleast_1d(np.asarray(s, dtype=float)) / R
        return np.column_stack(
            [R * np.cos(a), R * np.sin(a), a + np.pi / 2, np.full_like(a, 1 / R)]
        )

    return CarPath(pose, 2 * np.pi * R)


def stadium_path(a: float, R: float) -> CarPath:
    """Counter-clockwise oval: straights y = -R, +R for |x| <= a joined by half circles of
    radius R about (+-a, 0); s = 0 at (0, -R) heading +x."""
    ends = np.cumsum([0.0, a, np.pi * R, 2 * a, np.pi * R, a])

    def pose(s: np.ndarray) -> np.ndarray:
        laps, r = np.divmod(np.atleast_1d(np.asarray(s, dtype=float)), ends[-1])
        k = np.clip(np.searchsorted(ends, r, side="right") - 1, 0, 4)
        q = r - ends[k]
        one, zero = np.ones_like(q), np.zeros_like(q)
        pieces = [
            (q, -R * one, zero, zero),
            (a + R * np.sin(q / R), -R * np.cos(q / R), q / R, one / R),
            (a - q, R * one, np.pi * one, zero),
            (-a - R * np.sin(q / R), R * np.cos(q / R), np.pi + q / R, one / R),
            (-a + q, -R * one, 2 * np.pi * one, zero),
        ]
        out = np.zeros((len(q), 4))
        for i, piece in enumerate(pieces):
            out[k == i] = np.column_stack(piece)[k == i]
        out[:, 2] += 2 * np.pi * laps
        return out

    return CarPath(pose, float(ends[-1]))


def stadium_offset(px, py, a: float, R: float):
    """Signed distance (positive outwards) from the centre line of ``stadium_path(a, R)``, for
    numpy arrays or CasADi expressions; continuously differentiable except on the oval's axes
    inside it, where the car never is."""
    if isinstance(px, (ca.SX, ca.MX)):
        dx = ca.fabs(px) - a
        return ca.if_else(dx > 0, ca.sqrt(dx**2 + py**2 + 1e-12) - R, ca.fabs(py) - R)
    dx = np.abs(px) - a
    return np.where(dx > 0, np.sqrt(dx**2 + py**2) - R, np.abs(py) - R)


def path_reference(path: CarPath, V: float, L: float, ramp: float) -> tuple[Signal, Signal]:
    """State and control references for driving ``path`` from rest at speed V: arc length
    s = V s(t) (``_ramp``), xr = (x, y, psi, V s'(t)), ur = (V s''(t), atan(L kappa))."""

    def arc(t: np.ndarray) -> np.ndarray:
        return V * _ramp(t, ramp)

    def state(t: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        speed, _ = _derivatives(arc, t)
        return np.column_stack([path.pose(arc(t))[:, :3], speed])

    def control(t: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        _, acc = _derivatives(arc, t)
        return np.column_stack([acc, np.arctan(L * path.pose(arc(t))[:, 3])])

    return state, control


def body_points(x, ahead) -> list[tuple]:
    """Points ``ahead`` metres in front of the rear axle on the car's axis, for a CasADi state
    column (expressions) or numpy states (K, 4) (arrays)."""
    if isinstance(x, (ca.SX, ca.MX)):
        px, py, c, s = x[0], x[1], ca.cos(x[2]), ca.sin(x[2])
    else:
        px, py, c, s = x[:, 0], x[:, 1], np.cos(x[:, 2]), np.sin(x[:, 2])
    return [(px + k * c, py + k * s) for k in ahead]


def _car_ocp(
    name: str,
    params: dict,
    xr_fn: Signal,
    ur_fn: Signal,
    N: int,
    dt: float,
    q: tuple[float, float, float, float] = (20.0, 20.0, 2.0, 1.0),
    r: tuple[float, float] = (0.1, 2.0),
    terminal: float = 5.0,
    lateral: float = 5.0,
) -> tuple[OCP, ca.SX]:
    """The bicycle tracking OCP with the car's wheelbase and control limits: stage cost
    (x - xr)' Q (x - xr) + (u - ur)' R (u - ur), terminal cost ``terminal`` (x - xr)' Q (x - xr),
    and the lateral acceleration |v^2 tan(delta) / L| <= ``lateral`` (m/s^2), which keeps the
    tyres in the low-slip regime where the kinematic model holds."""
    ocp = OCP(name)
    x = ocp.state("x", 4, guess=xr_fn, labels=CAR_STATES)
    u = ocp.control(
        "u",
        2,
        lb=params["u_min"],
        ub=params["u_max"],
        guess=ur_fn(np.zeros(1))[0],
        labels=CAR_CONTROLS,
    )
    d = ocp.parameter("d", len(_CAR_DISTURBED), value=np.zeros(len(_CAR_DISTURBED)))
    xr = ocp.reference("xr", xr_fn)
    ur = ocp.reference("ur", ur_fn)
    ocp.dynamics(_disturbed(models.bicycle(x, u, L=params["L"]), d, _CAR_DISTURBED))
    Q, Ru = ca.DM(np.diag(q)), ca.DM(np.diag(r))
    e = x - xr
    ocp.stage_cost(ca.bilin(Q, e, e) + ca.bilin(Ru, u - ur, u - ur))
    ocp.terminal_cost(terminal * ca.bilin(Q, e, e))
    ocp.path_constraint(
        x[3] ** 2 * ca.tan(u[1]) / params["L"], lb=-lateral, ub=lateral, name="lateral acceleration"
    )
    ocp.measurement("position", x[0:2], std=0.01)
    ocp.measurement("heading", x[2], std=0.01)
    ocp.measurement("speed", x[3], std=0.02)
    ocp.initial_state()
    ocp.horizon(N * dt)
    return ocp, x


#: the car scenarios' estimator tuning: process noise std on position (m/s), heading (rad/s)
#: and speed (m/s^2), on the yaw-rate and acceleration disturbances d (rad/s^2, m/s^3); prior
#: std of the start state and of d
_CAR_ESTIMATION = {
    "velocity": [3],
    "process_std": np.array([0.05, 0.05, 0.1, 0.3]),
    "disturbance_std": 0.5,
    "initial_std": np.array([0.02, 0.02, 0.02, 0.05, 0.5, 0.5]),
}
#: how far (m) the car may leave its track or road before the run counts as failed
_CAR_MARGIN = 0.25


def _off_path(offsets: Callable[[np.ndarray], np.ndarray], limit: float, what: str, where: str):
    """A failure condition: 'what' when a distance (m) of the state (offsets of states (K, 4))
    exceeds limit + margin."""
    bound = limit + _CAR_MARGIN

    def failure(x: np.ndarray) -> tuple[str, str] | None:
        off = float(np.max(np.abs(offsets(x[None, :]))))
        if off > bound:
            return (
                what,
                f"{off:.2f} m from {where} (allowed {limit:g} m + margin {_CAR_MARGIN:g} m)",
            )
        return None

    return failure


def _tracking_outcome(xr_fn: Signal, window: float) -> Callable[[np.ndarray, np.ndarray], dict]:
    """Along-track and lateral errors against the time reference over t >= window."""

    def outcome(t: np.ndarray, x: np.ndarray) -> dict:
        sel = _window(t, window)
        ref = xr_fn(t[sel])
        dx, dy = (x[sel, :2] - ref[:, :2]).T
        c, s = np.cos(ref[:, 2]), np.sin(ref[:, 2])
        return {
            "RMS along-track error [m]": float(np.sqrt(np.mean((c * dx + s * dy) ** 2))),
            "RMS lateral error [m]": float(np.sqrt(np.mean((c * dy - s * dx) ** 2))),
            "mean speed [m/s]": float(np.mean(x[sel, 3])),
        }

    return outcome


def car_circle(mismatch: Mismatch = Mismatch(), R: float = 2.0, V: float = 1.5) -> Scenario:
    """Circle of radius 2 m at 1.5 m/s from rest, 0.3 m inside the circle; RMSE over one lap
    after t = 4 s; steering feed-forward atan(L / R) with the car's measured wheelbase."""
    plant = CarPlant(**mismatch.plant_options())
    p = plant.params
    path = circle_path(R)
    xr_fn, ur_fn = path_reference(path, V, p["L"], ramp=1.5)
    N, dt, window = 20, 0.05, 4.0
    ocp, _ = _car_ocp("car_circle", p, xr_fn, ur_fn, N, dt)
    return Scenario(
        "car",
        "circle",
        f"circle R = {R:g} m at {V:g} m/s from an offset start at rest",
        ocp,
        plant,
        np.array([R - 0.3, 0.0, np.pi / 2, 0.0]),
        round((window + path.length / V) / dt) * dt,
        dt,
        N,
        xr_fn,
        [0, 1],
        window,
        _CAR_DISTURBED,
        overlays=[Polyline(path.polyline(0, path.length), REFERENCE_RGBA, 0.01)],
        outcome=_tracking_outcome(xr_fn, window),
        failure=_off_path(
            lambda x: np.hypot(x[:, 0], x[:, 1]) - R, 0.5, "off the track", "the circle"
        ),
        **_CAR_ESTIMATION,
    )


def car_track(
    mismatch: Mismatch = Mismatch(), V: float = 2.5, half_width: float = 0.25
) -> Scenario:
    """A lap and a tenth of an oval (4 m straights, 1.5 m radius curves, 0.5 m wide) at
    2.5 m/s: soft constraints on the exact distance of both axle centres to the centre line keep
    the tyres on the track."""
    plant = CarPlant(**mismatch.plant_options())
    p = plant.params
    a, R = 2.0, 1.5
    path = stadium_path(a, R)
    ramp = 1.5
    xr_fn, ur_fn = path_reference(path, V, p["L"], ramp)
    N, dt = 20, 0.05
    ocp, x = _car_ocp("car_track", p, xr_fn, ur_fn, N, dt)
    limit = half_width - _HALF_WIDTH
    for k, (px, py) in enumerate(body_points(x, (0.0, p["L"]))):
        ocp.path_constraint(
            stadium_offset(px, py, a, R),
            lb=-limit,
            ub=limit,
            soft=True,
            weight=1e4,
            name=f"{('rear', 'front')[k]} axle on the track",
        )
    lap = path.length
    dense = path.polyline(0, lap, 4000)

    def outcome(t: np.ndarray, xs: np.ndarray) -> dict:
        offsets = [stadium_offset(px, py, a, R) for px, py in body_points(xs, (0.0, p["L"]))]
        worst = float(np.max(np.abs(offsets))) + _HALF_WIDTH
        nearest = np.argmin(
            np.hypot(xs[:, None, 0] - dense[None, :, 0], xs[:, None, 1] - dense[None, :, 1]), axis=1
        )
        step = (np.diff(nearest) + len(dense) // 2) % len(dense) - len(dense) // 2
        return {
            "laps completed": float(np.sum(step)) / len(dense),
            "max tyre offset from the centre line [m]": worst,
            "track half-width [m]": half_width,
            "stayed on the track": float(worst <= half_width),
        }

    edges = [path.polyline(0, lap, 400, offset=w) for w in (-half_width, half_width)]
    return Scenario(
        "car",
        "track",
        f"oval track {2 * half_width:g} m wide at {V:g} m/s, a full lap",
        ocp,
        plant,
        np.array([0.0, -R, 0.0, 0.0]),
        round((ramp / 2 + 1.1 * lap / V) / dt) * dt,
        dt,
        N,
        xr_fn,
        [0, 1],
        ramp,
        _CAR_DISTURBED,
        scenery={"track": edges},
        overlays=[
            Polyline(path.polyline(0, lap, offset=w), _EDGE_RGBA, 0.012)
            for w in (-half_width, half_width)
        ]
        + [Polyline(path.polyline(0, lap), REFERENCE_RGBA, 0.006)],
        outcome=outcome,
        failure=_off_path(
            lambda x: (
                np.abs([stadium_offset(px, py, a, R) for px, py in body_points(x, (0.0, p["L"]))])
                + _HALF_WIDTH
            ),
            half_width,
            "off the track",
            "the centre line (tyre edge)",
        ),
        **_CAR_ESTIMATION,
    )


def car_lane_change(mismatch: Mismatch = Mismatch(), V: float = 1.5) -> Scenario:
    """The right lane of a two-lane road (lanes 0.6 m wide) at 1.5 m/s, with an obstacle stopped
    in it, a little towards the road edge: soft constraints keep the footprint discs
    ``clearance`` away from it and the tyres on the road, so the controller swerves into the
    other lane and back while it tracks the right lane."""
    plant = CarPlant(**mismatch.plant_options())
    p = plant.params
    lane, obstacle, radius, clearance = 0.6, np.array([5.0, -0.08]), 0.2, 0.05
    road = (-lane / 2, 1.5 * lane)
    path = CarPath(lambda s: np.column_stack([s, 0 * s, 0 * s, 0 * s]))
    xr_fn, ur_fn = path_reference(path, V, p["L"], ramp=1.0)
    N, dt = 30, 0.05
    ocp, x = _car_ocp("car_lane_change", p, xr_fn, ur_fn, N, dt, q=(5.0, 5.0, 2.0, 1.0))
    for k, (cx, cy) in enumerate(body_points(x, _FOOTPRINT[0])):
        gap = ca.sqrt((cx - obstacle[0]) ** 2 + (cy - obstacle[1]) ** 2 + 1e-9)
        ocp.path_constraint(
            radius + _FOOTPRINT[1] + clearance - gap,
            soft=True,
            weight=1e4,
            name=f"obstacle clearance {k}",
        )
    for k, (_, py) in enumerate(body_points(x, (0.0, p["L"]))):
        ocp.path_constraint(
            py,
            lb=road[0] + _HALF_WIDTH,
            ub=road[1] - _HALF_WIDTH,
            soft=True,
            weight=1e4,
            name=f"axle {k} on the road",
        )

    def outcome(t: np.ndarray, xs: np.ndarray) -> dict:
        gaps = [
            np.hypot(cx - obstacle[0], cy - obstacle[1]) - radius - _FOOTPRINT[1]
            for cx, cy in body_points(xs, _FOOTPRINT[0])
        ]
        ys = np.concatenate([py for _, py in body_points(xs, (0.0, p["L"]))])
        return {
            "min footprint clearance to the obstacle [m]": float(np.min(gaps)),
            "max lateral displacement [m]": float(xs[:, 1].max()),
            "tyres on the road": float(
                ys.min() - _HALF_WIDTH >= road[0] - 1e-9
                and ys.max() + _HALF_WIDTH <= road[1] + 1e-9
            ),
            "final lateral error [m]": float(abs(xs[-1, 1])),
        }

    end = 12.0
    edges = [np.array([[-1.0, y], [end, y]]) for y in road]
    return Scenario(
        "car",
        "lane_change",
        "lane change around a stopped obstacle on a two-lane road",
        ocp,
        plant,
        np.zeros(4),
        8.0,
        dt,
        N,
        xr_fn,
        [0, 1],
        0.0,
        _CAR_DISTURBED,
        scenery={"track": edges, "obstacles": [(*obstacle, radius)]},
        overlays=[Polyline(e, _EDGE_RGBA, 0.012) for e in edges]
        + [
            Polyline(np.array([[-1.0, lane / 2], [end, lane / 2]]), (0.9, 0.8, 0.2, 0.8), 0.006),
            Polyline(np.array([[-1.0, 0.0], [end, 0.0]]), REFERENCE_RGBA, 0.006),
            Solid("cylinder", (*obstacle, 0.08), (radius, 0.08)),
        ],
        outcome=outcome,
        failure=_off_path(
            lambda x: (
                np.abs([py - np.mean(road) for _, py in body_points(x, (0.0, p["L"]))])
                + _HALF_WIDTH
            ),
            0.5 * (road[1] - road[0]),
            "off the road",
            "the middle of the road (tyre edge)",
        ),
        **_CAR_ESTIMATION,
    )


SCENARIOS: dict[str, dict[str, Callable[..., Scenario]]] = {
    "drone": {
        "hover": drone_hover,
        "point": drone_point,
        "figure8": drone_figure8,
        "obstacle": drone_obstacle,
    },
    "car": {"circle": car_circle, "track": car_track, "lane_change": car_lane_change},
}

#: the scenario ``nmpc sim VEHICLE`` runs without ``--scenario``
DEFAULT_SCENARIO = {"drone": "figure8", "car": "circle"}


def build(vehicle: str, name: str, mismatch: Mismatch = Mismatch()) -> Scenario:
    """The scenario ``name`` of ``vehicle`` ("drone" or "car") with the given mismatch."""
    if vehicle not in SCENARIOS:
        raise ValueError(f"unknown vehicle {vehicle!r}; choose from {sorted(SCENARIOS)}")
    if name not in SCENARIOS[vehicle]:
        raise ValueError(
            f"unknown {vehicle} scenario {name!r}; choose from {sorted(SCENARIOS[vehicle])}"
        )
    scn = SCENARIOS[vehicle][name](mismatch)
    if isinstance(mismatch.noise, dict):
        prob = scn.ocp.compile()
        std = np.zeros(prob.nx)
        for quantity, value in mismatch.noise.items():
            std[measured_states(prob, quantity)] = value
        scn.plant.noise_std = std
    return scn


def measured_states(prob: CompiledOCP, name: str) -> list[int]:
    """The state each entry of the measurement 'name' reads: its noise, in the measured units,
    is noise on those states of the plant. Raises ValueError for an unknown measurement or
    one that is not a selection of states."""
    where = block_slices(prob.measurement_names)
    if name not in where:
        raise ValueError(f"unknown measurement {name!r}; the scenario measures {sorted(where)}")
    rows = where[name]
    n = rows.stop - rows.start
    x, p = ca.SX.sym("x", prob.nx), ca.SX.sym("p", prob.np_)
    y = prob.y(x, p)[rows]
    J = ca.jacobian(y, x)
    selects = not ca.depends_on(J, ca.vertcat(x, p)) and not ca.depends_on(y, p)
    J = np.array(ca.evalf(J)) if selects else np.zeros((n, prob.nx))
    if not (selects and np.all(np.sort(J, axis=1)[:, :-1] == 0) and np.all(J.max(axis=1) == 1)):
        raise ValueError(f"measurement {name!r} is not a selection of states")
    return [int(i) for i in J.argmax(axis=1)]
