"""MuJoCo plants for the quadrotor and the Ackermann car, measured in the prediction models' states.

``QuadrotorPlant`` matches ``ocp.models.quadrotor`` and ``CarPlant`` approximates
``ocp.models.bicycle``. Both hold each control over ``apply(u, dt)`` with ``dt / timestep``
physics substeps, so the control period and the physics timestep are independent settings.
The model parameters an OCP needs are read from the compiled ``MjModel``
(``quadrotor_parameters``, ``car_parameters``), so the prediction model and the plant cannot
silently disagree.

MuJoCo conventions used here: free-joint ``qpos`` is the body origin in the world frame followed
by the quaternion (w, x, y, z); free-joint ``qvel`` is the world-frame linear velocity of the body
origin followed by the angular velocity in the body frame.
"""

from __future__ import annotations

from abc import abstractmethod
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import mujoco  # imported after sims/__init__.py has chosen the OpenGL backend
import numpy as np

from nmpc.mpc.plant import Plant
from nmpc.ocp.validate import array, choice, integer, positive, real, text, vector

ASSETS = Path(__file__).parent / "assets"

INTEGRATORS: dict[str, mujoco.mjtIntegrator] = {
    name.removeprefix("mjINT_").lower(): value
    for name, value in mujoco.mjtIntegrator.__members__.items()
}

_DIVERGENCE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


def asset_path(name: str) -> Path:
    """Path of a shipped MJCF asset, e.g. ``asset_path("car.xml")``."""
    path = ASSETS / name
    if not path.is_file():
        shipped = sorted(p.name for p in ASSETS.glob("*.xml"))
        raise ValueError(f"no asset {name!r} in {ASSETS}; shipped assets: {shipped}")
    return path


def load_model(xml: str | Path) -> mujoco.MjModel:
    """Compile an MJCF file: a shipped asset name (``"car.xml"``) or a path to a file."""
    path = Path(xml)
    if not path.is_file():
        path = asset_path(str(xml))
    return mujoco.MjModel.from_xml_path(str(path))


def _vector(value: object, n: int, what: str) -> np.ndarray:
    """``value`` as a finite float vector of ``n`` entries (shape (n,), (n, 1) or (1, n))."""
    a = array(value, what)
    if a.shape not in ((n,), (n, 1), (1, n)):
        raise ValueError(f"{what} must have shape ({n},), got shape {a.shape}")
    a = a.reshape(n).copy()
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite, got {a}")
    return a


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    """Id of the named model element, with a clear error if it is missing."""
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"the model has no {kind.name.removeprefix('mjOBJ_').lower()} {name!r}")
    return i


def _wrap_angle(a: float) -> float:
    """Angle mapped into [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _zyx_quat(psi: float, theta: float = 0.0, phi: float = 0.0) -> np.ndarray:
    """Quaternion (w, x, y, z) of the ZYX Euler angles: R = Rz(psi) Ry(theta) Rx(phi)."""
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, np.array([psi, theta, phi]), "zyx")
    return quat


def _rotation(quat: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a quaternion (w, x, y, z)."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat / np.linalg.norm(quat))
    return mat.reshape(3, 3)


@dataclass(frozen=True)
class Disturbance:
    """Constant external effects on a plant (all neutral by default).

    ``wind``: world-frame force (N) on the main body's centre of mass (``xfrc_applied``).
    ``payload``: mass (kg) added at the main body's centre of mass (negative removes mass).
    ``friction_scale``: factor on the friction coefficients of every geom (floor and tyres).
    """

    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)
    payload: float = 0.0
    friction_scale: float = 1.0


class MujocoPlant(Plant):
    """A ``Plant`` simulated by MuJoCo around one free-floating main body.

    ``xml``: asset name or MJCF path (default: the subclass's asset). ``timestep``: physics
    timestep in s (default: the model's). ``integrator``: one of ``INTEGRATORS`` ("euler", "rk4",
    "implicit", "implicitfast", "discrete"; default: the model's). ``delay``: actuation delay in
    control steps; a control passed to ``apply`` acts ``delay`` calls later, and the idle control
    ``u_idle`` acts until then. ``noise_std``: standard deviation of additive Gaussian measurement
    noise on ``state`` (scalar or per state), drawn from ``rng`` (a ``numpy`` Generator or a seed).
    ``disturbance``: initial ``Disturbance``, changeable later with ``set_disturbance``; it edits
    ``self.model``, so read model parameters before applying one (``params`` already holds the
    nominal values).
    """

    default_xml: str
    body_name: str
    default_state: tuple[float, ...]
    yaw_index: int
    u_idle: np.ndarray
    params: dict

    def __init__(
        self,
        xml: str | Path | None = None,
        *,
        timestep: float | None = None,
        integrator: str | None = None,
        delay: int = 0,
        noise_std: float | np.ndarray = 0.0,
        rng: np.random.Generator | int | None = None,
        disturbance: Disturbance | None = None,
    ) -> None:
        self.model = load_model(self.default_xml if xml is None else xml)
        if timestep is not None:
            self.model.opt.timestep = positive(timestep, "timestep")
        if integrator is not None:
            key = choice(text(integrator, "integrator").lower(), "integrator", INTEGRATORS)
            self.model.opt.integrator = INTEGRATORS[key]
        self.delay = integer(delay, "delay", minimum=0)
        std = vector(noise_std, "noise_std", self.nx, broadcast=True)
        if (std < 0).any():
            raise ValueError(f"noise_std must be non-negative, got {std.tolist()}")
        self.noise_std = std
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.data = mujoco.MjData(self.model)
        self.body_id = _id(self.model, mujoco.mjtObj.mjOBJ_BODY, self.body_name)
        root = _id(self.model, mujoco.mjtObj.mjOBJ_JOINT, "root")
        if self.model.jnt_type[root] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError("joint 'root' of the main body must be a free joint")
        self._qadr = int(self.model.jnt_qposadr[root])
        self._vadr = int(self.model.jnt_dofadr[root])
        self._nominal_mass = float(self.model.body_mass[self.body_id])
        self._nominal_friction = self.model.geom_friction.copy()
        self._configure()
        self._pending: deque[np.ndarray] = deque()
        self.set_disturbance(disturbance or Disturbance())
        self.reset(np.array(self.default_state))

    @abstractmethod
    def _configure(self) -> None:
        """Read ``params`` from the nominal model and set ``u_idle`` and element ids."""

    @abstractmethod
    def _write_state(self, x: np.ndarray) -> None:
        """Set ``qpos``/``qvel`` (after ``mj_resetData``) to the model-coordinate state ``x``."""

    @abstractmethod
    def _read_state(self, yaw_ref: float) -> np.ndarray:
        """The noise-free state from ``qpos``/``qvel``, yaw unwrapped to be near ``yaw_ref``."""

    @abstractmethod
    def _clip(self, u: np.ndarray) -> np.ndarray:
        """The control clipped to the actuator limits."""

    @abstractmethod
    def _write_control(self, u: np.ndarray) -> None:
        """Set ``data.ctrl`` from a clipped control."""

    @property
    def timestep(self) -> float:
        """The physics timestep in seconds."""
        return float(self.model.opt.timestep)

    @property
    def disturbance(self) -> Disturbance:
        """The disturbance currently acting."""
        return self._disturbance

    def set_disturbance(self, disturbance: Disturbance) -> None:
        """Apply ``disturbance`` from now on (replacing the previous one)."""
        wind = _vector(disturbance.wind, 3, "wind")
        mass = self._nominal_mass + float(disturbance.payload)
        if not (np.isfinite(mass) and mass > 0):
            raise ValueError(f"payload {disturbance.payload} leaves a non-positive body mass")
        scale = float(disturbance.friction_scale)
        if not (np.isfinite(scale) and scale > 0):
            raise ValueError(f"friction_scale must be positive, got {scale}")
        self.model.body_mass[self.body_id] = mass
        self.model.geom_friction[:] = self._nominal_friction * scale
        # the inertia MuJoCo derives from the masses at compile time (without this the payload
        # weighs but does not add inertia); a scratch MjData leaves the running state alone
        mujoco.mj_setConst(self.model, mujoco.MjData(self.model))
        self.data.xfrc_applied[self.body_id, :3] = wind
        self._disturbance = disturbance

    def reset(self, x0: np.ndarray, t0: float = 0.0) -> np.ndarray:
        """Put the plant into state ``x0`` at time ``t0``; return the measured state."""
        x0 = _vector(x0, self.nx, "state")
        t0 = real(t0, "t0")
        mujoco.mj_resetData(self.model, self.data)
        self._write_state(x0)
        self.data.time = float(t0)
        self.data.xfrc_applied[self.body_id, :3] = self._disturbance.wind
        mujoco.mj_forward(self.model, self.data)
        self._pending = deque(self.u_idle.copy() for _ in range(self.delay))
        self._u_applied = self.u_idle.copy()
        self._measure(float(x0[self.yaw_index]))
        return self.state

    @property
    def state(self) -> np.ndarray:
        """The measured state (true state plus noise) in the prediction model's coordinates."""
        return self._measured.copy()

    @property
    def true_state(self) -> np.ndarray:
        """The noise-free state in the prediction model's coordinates."""
        return self._true.copy()

    @property
    def t(self) -> float:
        """The simulation time in seconds."""
        return float(self.data.time)

    @property
    def applied_control(self) -> np.ndarray:
        """The control that acted during the last ``apply`` (clipped and delayed)."""
        return self._u_applied.copy()

    def apply(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold control ``u`` for ``dt`` seconds; return the measured state afterwards.

        ``dt`` must be a whole multiple of the physics timestep. ``u`` is clipped to the actuator
        limits. Raises ``RuntimeError`` if MuJoCo reports a diverged simulation.
        """
        u = self._clip(_vector(u, self.nu, "control"))
        steps = self._substeps(dt)
        if self.delay:
            self._pending.append(u)
            u = self._pending.popleft()
        self._u_applied = u
        self._write_control(u)
        for _ in range(steps):
            t = self.t
            mujoco.mj_step(self.model, self.data)
            if any(self.data.warning[w].number for w in _DIVERGENCE_WARNINGS):
                raise RuntimeError(
                    f"MuJoCo simulation diverged at t = {t:.4f} s (bad qpos/qvel/qacc) and MuJoCo "
                    "reset its data; reduce the timestep or the control, then call reset()"
                )
        mujoco.mj_forward(self.model, self.data)
        self._measure(float(self._true[self.yaw_index]))
        return self.state

    def _substeps(self, dt: float) -> int:
        """Number of physics steps in ``dt``, which must be a positive multiple of the timestep."""
        dt = positive(dt, "dt")
        steps = round(dt / self.timestep)
        if steps < 1 or abs(steps * self.timestep - dt) > 1e-9 * max(dt, 1.0):
            raise ValueError(
                f"dt = {dt} s must be a positive whole multiple of the physics timestep "
                f"{self.timestep} s"
            )
        return steps

    def _measure(self, yaw_ref: float) -> None:
        """Read the true state and draw its noisy measurement."""
        self._true = self._read_state(yaw_ref)
        noise = self.rng.normal(0.0, self.noise_std) if np.any(self.noise_std) else 0.0
        self._measured = self._true + noise


def quadrotor_parameters(model: mujoco.MjModel) -> dict:
    """Parameters of ``ocp.models.quadrotor`` read from a quadrotor ``MjModel``.

    Returns ``m``, ``arm``, ``J``, ``kappa``, ``g`` (the model's keyword arguments) and the thrust
    bounds ``u_min``, ``u_max`` (arrays of 4, N). Raises ``ValueError`` if the model does not have
    the layout the prediction model assumes (centre of mass at the body origin, principal axes
    along the body axes, X rotor layout, thrust along body z, yaw reaction signs -, +, -, +).
    """
    body = _id(model, mujoco.mjtObj.mjOBJ_BODY, "quadrotor")
    if np.any(np.abs(model.body_ipos[body]) > 1e-12) or np.any(
        np.abs(model.body_iquat[body] - [1, 0, 0, 0]) > 1e-12
    ):
        raise ValueError("the quadrotor's inertial frame must coincide with its body frame")
    gravity = model.opt.gravity
    if abs(gravity[0]) > 0 or abs(gravity[1]) > 0 or gravity[2] >= 0:
        raise ValueError(f"gravity must point along -z, got {gravity}")
    sites = [_id(model, mujoco.mjtObj.mjOBJ_SITE, f"rotor{i}") for i in range(1, 5)]
    acts = [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"thrust{i}") for i in range(1, 5)]
    pos = model.site_pos[sites]
    d = float(np.mean(np.abs(pos[:, :2])))
    layout = d * np.array([[1, -1], [-1, -1], [-1, 1], [1, 1]])
    if np.any(np.abs(pos[:, :2] - layout) > 1e-9 * max(d, 1.0)) or np.any(pos[:, 2] != 0):
        raise ValueError(f"rotor sites must be at (+d,-d), (-d,-d), (-d,+d), (+d,+d), got {pos}")
    gear = model.actuator_gear[acts]
    kappa = float(np.mean(np.abs(gear[:, 5])))
    expected = np.column_stack(
        [np.zeros((4, 2)), np.ones(4), np.zeros((4, 2)), kappa * np.array([-1, 1, -1, 1])]
    )
    if (
        np.any(model.actuator_trntype[acts] != mujoco.mjtTrn.mjTRN_SITE)
        or np.any(model.actuator_trnid[acts, 0] != sites)
        or np.any(np.abs(gear - expected) > 1e-12)
        or np.any(model.actuator_dyntype[acts] != mujoco.mjtDyn.mjDYN_NONE)
        or np.any(model.actuator_gainprm[acts, 0] != 1)
        or np.any(model.actuator_biastype[acts] != mujoco.mjtBias.mjBIAS_NONE)
        or np.any(model.site_quat[sites] != [1, 0, 0, 0])
    ):
        raise ValueError(
            "thrust actuators must be unit-gain site forces along body z with yaw "
            "reaction torques of signs -, +, -, +"
        )
    limits = model.actuator_ctrlrange[acts]
    return {
        "m": float(model.body_mass[body]),
        "arm": float(np.sqrt(2.0) * d),
        "J": tuple(float(j) for j in model.body_inertia[body]),
        "kappa": kappa,
        "g": float(-gravity[2]),
        "u_min": limits[:, 0].copy(),
        "u_max": limits[:, 1].copy(),
    }


class QuadrotorPlant(MujocoPlant):
    """The quadrotor of ``quadrotor.xml`` (or ``quadrotor_heavy.xml``) in the states of
    ``ocp.models.quadrotor``.

    State ``[px, py, pz, vx, vy, vz, phi, theta, psi, p, q, r]``: centre-of-mass position and
    world velocity, ZYX Euler angles (yaw unwrapped continuously between measurements, so it may
    leave [-pi, pi)), body rates. Control: the four rotor thrusts (N), clipped to ``ctrlrange``.
    ``u_idle`` (acting during an actuation delay) is the hover thrust. Default state: hovering
    position (0, 0, 1) at rest.
    """

    nx = 12
    nu = 4
    default_xml = "quadrotor.xml"
    body_name = "quadrotor"
    default_state = (0.0, 0.0, 1.0) + (0.0,) * 9
    yaw_index = 8

    def _configure(self) -> None:
        self.params = quadrotor_parameters(self.model)
        self._acts = [
            _id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"thrust{i}") for i in range(1, 5)
        ]
        hover = self.params["m"] * self.params["g"] / 4.0
        self.u_idle = np.clip(np.full(4, hover), self.params["u_min"], self.params["u_max"])

    def _write_state(self, x: np.ndarray) -> None:
        phi, theta, psi = x[6:9]
        if abs(theta) >= np.pi / 2:
            raise ValueError(
                f"pitch theta = {theta} is outside (-pi/2, pi/2), where ZYX Euler "
                "angles are singular"
            )
        q, v = self._qadr, self._vadr
        self.data.qpos[q : q + 3] = x[0:3]
        self.data.qpos[q + 3 : q + 7] = _zyx_quat(psi, theta, phi)
        self.data.qvel[v : v + 3] = x[3:6]
        self.data.qvel[v + 3 : v + 6] = x[9:12]

    def _read_state(self, yaw_ref: float) -> np.ndarray:
        q, v = self._qadr, self._vadr
        R = _rotation(self.data.qpos[q + 3 : q + 7])
        phi = np.arctan2(R[2, 1], R[2, 2])
        theta = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
        psi = yaw_ref + _wrap_angle(np.arctan2(R[1, 0], R[0, 0]) - yaw_ref)
        return np.concatenate(
            [
                self.data.qpos[q : q + 3],
                self.data.qvel[v : v + 3],
                [phi, theta, psi],
                self.data.qvel[v + 3 : v + 6],
            ]
        )

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return np.clip(u, self.params["u_min"], self.params["u_max"])

    def _write_control(self, u: np.ndarray) -> None:
        self.data.ctrl[self._acts] = u


def ackermann_angles(delta: float, L: float, track: float) -> tuple[float, float]:
    """Left and right front-wheel angles (rad) for the bicycle steering angle ``delta``.

    Both wheels then roll about the bicycle's turning centre on the rear-axle line, at radius
    ``L / tan(delta)`` from the rear-axle centre. With t = tan(delta):
    tan(left) = L t / (L - track t / 2), tan(right) = L t / (L + track t / 2); the inner wheel
    turns further.
    """
    t = np.tan(delta)
    return (
        float(np.arctan2(L * t, L - 0.5 * track * t)),
        float(np.arctan2(L * t, L + 0.5 * track * t)),
    )


_WHEELS = ("wheel_rl", "wheel_rr", "wheel_fl", "wheel_fr")


def car_parameters(model: mujoco.MjModel) -> dict:
    """Parameters of ``ocp.models.bicycle`` and the car's limits read from a car ``MjModel``.

    Returns ``L`` (wheelbase, m, from the wheel body positions), ``track`` (m, between the front
    wheel centres, which are the steering pivots), ``wheel_radius`` (m), ``mass`` (kg, the whole
    car), ``effective_mass`` (kg, the mass plus the wheels' axle inertia / radius^2),
    ``drive_gain`` (total rear-wheel torque in N m per unit of the "drive" control), and the
    bicycle control bounds ``u_min``, ``u_max`` = [a, delta] (m/s^2, rad): the acceleration the
    motor torque limit gives on ``effective_mass``, and the steering angle whose inner Ackermann
    wheel angle reaches the servo limit. Raises ``ValueError`` if the chassis origin is not the
    rear-axle centre or the drive is not a tendon on the two rear wheels.
    """
    chassis = _id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    R0 = data.xmat[chassis].reshape(3, 3)
    bodies = {w: _id(model, mujoco.mjtObj.mjOBJ_BODY, w) for w in _WHEELS}
    local = {w: R0.T @ (data.xpos[b] - data.xpos[chassis]) for w, b in bodies.items()}
    rear = 0.5 * (local["wheel_rl"] + local["wheel_rr"])
    front = 0.5 * (local["wheel_fl"] + local["wheel_fr"])
    if np.linalg.norm(rear) > 1e-9 or np.linalg.norm(front[1:]) > 1e-9:
        raise ValueError(
            f"the chassis origin must be the rear-axle centre (got {rear}) with the "
            f"front axle straight ahead (got {front})"
        )
    L = float(front[0])
    track = float(local["wheel_fl"][1] - local["wheel_fr"][1])
    radii = [
        model.geom_size[_id(model, mujoco.mjtObj.mjOBJ_GEOM, "tyre" + w[5:]), 0] for w in _WHEELS
    ]
    if np.ptp(radii) > 1e-12:
        raise ValueError(f"all tyres must have the same radius, got {radii}")
    r = float(radii[0])
    mass = float(np.sum(model.body_mass[model.body_rootid == chassis]))
    axle_inertia = 0.0
    for b in bodies.values():
        axis = model.jnt_axis[model.body_jntadr[b]]
        Rb = _rotation(model.body_iquat[b])
        axle_inertia += float(axis @ Rb @ np.diag(model.body_inertia[b]) @ Rb.T @ axis)
    effective_mass = mass + axle_inertia / r**2

    drive = _id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "drive")
    tendon = int(model.actuator_trnid[drive, 0])
    wraps = slice(model.tendon_adr[tendon], model.tendon_adr[tendon] + model.tendon_num[tendon])
    rear_joints = {model.body_jntadr[bodies["wheel_rl"]], model.body_jntadr[bodies["wheel_rr"]]}
    if (
        model.actuator_trntype[drive] != mujoco.mjtTrn.mjTRN_TENDON
        or set(model.wrap_objid[wraps]) != rear_joints
    ):
        raise ValueError("actuator 'drive' must act on a fixed tendon of the two rear wheel joints")
    drive_gain = float(
        model.actuator_gear[drive, 0]
        * model.actuator_gainprm[drive, 0]
        * np.sum(model.wrap_prm[wraps])
    )
    torque = model.actuator_ctrlrange[drive] * drive_gain
    steer = [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, s) for s in ("steer_fl", "steer_fr")]
    servo_max = float(np.min(np.abs(model.actuator_ctrlrange[steer])))
    delta_max = float(np.arctan(L * np.tan(servo_max) / (L + 0.5 * track * np.tan(servo_max))))
    return {
        "L": L,
        "track": track,
        "wheel_radius": r,
        "mass": mass,
        "effective_mass": effective_mass,
        "drive_gain": drive_gain,
        "u_min": np.array([min(torque) / (effective_mass * r), -delta_max]),
        "u_max": np.array([max(torque) / (effective_mass * r), delta_max]),
    }


class CarPlant(MujocoPlant):
    """The RC car of ``car.xml`` in the states of ``ocp.models.bicycle``.

    State ``[px, py, psi, v]``: rear-axle centre position (m), yaw of the chassis x axis (rad,
    unwrapped continuously between measurements), forward speed of the rear-axle centre (m/s,
    world velocity projected on the heading). Control ``[a, delta]``, clipped to
    ``params["u_min"], params["u_max"]``:

    * ``a`` (m/s^2) is turned open loop into the command of the single drive motor, which drives
      both rear wheels through the open differential of ``car.xml`` (a fixed tendon): total wheel
      torque ``effective_mass * wheel_radius * a``, the force ``m a`` at the tyres including the
      wheels' spin inertia. No speed loop: rolling and bearing losses, tyre slip, load transfer
      and the 0.05 s motor lag make the speed drift from the integral of ``a``, a deliberate
      source of model mismatch that the controller's feedback has to correct.
    * ``delta`` (rad) is the bicycle steering angle, sent to the two steering servos as the
      Ackermann wheel angles (``ackermann_angles``); the servos lag (0.02 s, slewing at most
      5 rad/s) and the tyres slip sideways, so the yaw rate differs from ``v tan(delta) / L``.

    ``u_idle`` is zero. Reset puts the car on the floor with its wheels rolling at ``v``, straight
    steering and an idle motor. Default state: at rest at the origin, facing +x.
    """

    nx = 4
    nu = 2
    default_xml = "car.xml"
    body_name = "chassis"
    default_state = (0.0, 0.0, 0.0, 0.0)
    yaw_index = 2

    def _configure(self) -> None:
        self.params = car_parameters(self.model)
        act = mujoco.mjtObj.mjOBJ_ACTUATOR
        self._steer = [_id(self.model, act, "steer_fl"), _id(self.model, act, "steer_fr")]
        self._drive = _id(self.model, act, "drive")
        self._wheel_dofs = [
            int(self.model.jnt_dofadr[_id(self.model, mujoco.mjtObj.mjOBJ_JOINT, w)])
            for w in _WHEELS
        ]
        self.u_idle = np.zeros(2)

    def _write_state(self, x: np.ndarray) -> None:
        px, py, psi, v = x
        r = self.params["wheel_radius"]
        q, dof = self._qadr, self._vadr
        self.data.qpos[q : q + 3] = (px, py, r)
        self.data.qpos[q + 3 : q + 7] = _zyx_quat(psi)
        self.data.qvel[dof : dof + 3] = (v * np.cos(psi), v * np.sin(psi), 0.0)
        self.data.qvel[self._wheel_dofs] = v / r

    def _read_state(self, yaw_ref: float) -> np.ndarray:
        q, dof = self._qadr, self._vadr
        R = _rotation(self.data.qpos[q + 3 : q + 7])
        psi = yaw_ref + _wrap_angle(np.arctan2(R[1, 0], R[0, 0]) - yaw_ref)
        vx, vy = self.data.qvel[dof : dof + 2]
        speed = vx * np.cos(psi) + vy * np.sin(psi)
        return np.array([self.data.qpos[q], self.data.qpos[q + 1], psi, speed])

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return np.clip(u, self.params["u_min"], self.params["u_max"])

    def _write_control(self, u: np.ndarray) -> None:
        a, delta = u
        p = self.params
        self.data.ctrl[self._steer] = ackermann_angles(delta, p["L"], p["track"])
        self.data.ctrl[self._drive] = p["effective_mass"] * p["wheel_radius"] * a / p["drive_gain"]
