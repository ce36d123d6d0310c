"""Tests of the MuJoCo plants, their model parameters and offscreen rendering."""

from __future__ import annotations

import copy
import inspect

import casadi as ca
import imageio.v2 as iio2
import imageio.v3 as iio3
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nmpc.ocp.models import bicycle, quadrotor
from nmpc.sims.plants import (
    CarPlant,
    Disturbance,
    QuadrotorPlant,
    ackermann_angles,
    car_parameters,
    load_model,
    quadrotor_parameters,
)
from nmpc.sims.render import Polyline, try_make_recorder

QUAD_KEYS = ("m", "arm", "J", "kappa", "g")


def _model_trajectory(f, kwargs: dict, x0: np.ndarray, u: np.ndarray, times: np.ndarray):
    """States of ``x' = f(x, u, **kwargs)`` at ``times`` from CVODES with tight tolerances."""
    x = ca.SX.sym("x", len(x0))
    p = ca.SX.sym("u", len(u))
    ode = ca.Function("f", [x, p], [f(x, p, **kwargs)])
    integ = ca.integrator(
        "F",
        "cvodes",
        {"x": x, "p": p, "ode": ode(x, p)},
        0.0,
        times,
        {"abstol": 1e-12, "reltol": 1e-12},
    )
    return np.array(integ(x0=x0, p=u)["xf"]).T


def test_quadrotor_matches_model_with_rk4():
    plant = QuadrotorPlant(integrator="rk4", timestep=1e-3)
    kwargs = {k: plant.params[k] for k in QUAD_KEYS}
    x0 = np.array([0.1, -0.2, 1.0, 0.3, 0.1, -0.1, 0.05, -0.03, 0.4, 0.2, -0.1, 0.3])
    u = np.array([0.0700, 0.0703, 0.0701, 0.0699])  # above hover, slightly asymmetric
    dt, steps = 0.01, 100
    plant.reset(x0)
    sim = np.array([plant.apply(u, dt) for _ in range(steps)])
    ref = _model_trajectory(quadrotor, kwargs, x0, u, dt * np.arange(1, steps + 1))
    pos_err = np.max(np.abs(sim[:, :3] - ref[:, :3]))
    state_err = np.max(np.abs(sim - ref))
    print(
        f"\nquadrotor RK4 vs ocp.models.quadrotor over 1 s: max position error {pos_err:.2e} m, "
        f"max state error {state_err:.2e}"
    )
    assert np.ptp(sim[:, 2]) > 0.05 and np.ptp(sim[:, 8]) > 0.05  # it really climbs and yaws
    # the same ODE: MuJoCo's RK4 at 1 ms against CVODES at 1e-12, measured 2.2e-10 m; 10x
    assert pos_err < 2e-9
    assert plant.t == pytest.approx(1.0, abs=1e-14)  # 100 steps of 0.01 s: measured 6.7e-16


def test_a_payload_adds_inertia_as_well_as_weight():
    payload = 0.2 * 0.027
    plant = QuadrotorPlant(
        integrator="rk4", timestep=1e-3, disturbance=Disturbance(payload=payload)
    )
    kwargs = {k: plant.params[k] for k in QUAD_KEYS}
    kwargs["m"] += payload  # the model of the heavier drone
    x0 = np.array([0.0, 0.0, 1.0, 0.2, 0.0, 0.0, 0.1, -0.05, 0.0, 0.0, 0.0, 0.0])
    u = np.array([0.0800, 0.0805, 0.0802, 0.0799])
    plant.reset(x0)
    sim = np.array([plant.apply(u, 0.01) for _ in range(50)])
    ref = _model_trajectory(quadrotor, kwargs, x0, u, 0.01 * np.arange(1, 51))
    err = np.max(np.abs(sim[:, :3] - ref[:, :3]))
    print(f"\n20 % payload against the model of the heavier drone: max position error {err:.1e} m")
    assert err < 1e-9  # measured 6.9e-11; 2e-2 when the payload only weighed (no inertia)


@pytest.mark.parametrize(
    ("plant_cls", "x"),
    [
        (QuadrotorPlant, [0.3, -1.0, 2.0, 0.5, -0.2, 0.1, 0.2, -0.4, 4.0, 0.3, -0.6, 1.2]),
        (QuadrotorPlant, [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -2.9, 1.2, -3.5, 0.0, 0.0, 0.0]),
        (CarPlant, [1.5, -2.0, 2.5, 1.2]),
        (CarPlant, [0.0, 0.0, -7.0, -0.5]),
    ],
)
def test_reset_state_round_trips(plant_cls, x):
    plant = plant_cls()
    assert np.allclose(plant.reset(x, t0=2.0), x, atol=1e-12, rtol=0)
    assert np.allclose(plant.state, x, atol=1e-12, rtol=0)
    assert plant.t == 2.0


def test_yaw_is_unwrapped_continuously():
    plant = QuadrotorPlant(integrator="rk4")
    plant.reset([0, 0, 1, 0, 0, 0, 0, 0, 3.0, 0, 0, 2.0])  # yawing at 2 rad/s through +pi
    yaw = [plant.apply(plant.u_idle, 0.02)[8] for _ in range(50)]
    assert np.allclose(np.diff(yaw), 0.04, rtol=0, atol=1e-14)  # measured 9.2e-16
    assert yaw[-1] == pytest.approx(5.0, abs=1e-14)  # measured 0


def test_parameters_read_from_mjmodel_are_nominal():
    quad = quadrotor_parameters(QuadrotorPlant().model)
    nominal = {
        k: v.default for k, v in inspect.signature(quadrotor).parameters.items() if k in QUAD_KEYS
    }
    assert nominal == {
        "m": 0.027,
        "arm": 0.046,
        "J": (1.4e-5, 1.4e-5, 2.17e-5),
        "kappa": 0.006,
        "g": 9.81,
    }
    for k in QUAD_KEYS:
        assert np.allclose(quad[k], nominal[k], rtol=1e-12, atol=0), k
    assert np.array_equal(quad["u_min"], np.zeros(4))
    assert np.array_equal(quad["u_max"], np.full(4, 0.15))

    heavy = quadrotor_parameters(load_model("quadrotor_heavy.xml"))
    assert heavy["m"] == pytest.approx(1.3, abs=1e-12)  # read from the XML: measured 0
    # thrust-to-weight about 4 (the XML's rounded ctrlrange): measured 3.99906
    assert 4 * heavy["u_max"][0] / (heavy["m"] * heavy["g"]) == pytest.approx(4.0, abs=2e-3)

    car = car_parameters(CarPlant().model)
    assert car["L"] == pytest.approx(0.26, abs=1e-12)
    assert car["track"] == pytest.approx(0.2, abs=1e-12)
    assert car["wheel_radius"] == pytest.approx(0.05, abs=1e-12)  # measured 0
    assert car["mass"] == pytest.approx(1.54, abs=1e-12)  # sum of the bodies: measured 2.2e-16
    inner, _ = ackermann_angles(car["u_max"][1], car["L"], car["track"])
    assert inner == pytest.approx(0.6, abs=1e-12)  # the steering servo limit: measured 1.1e-16
    assert car["u_min"][0] == -car["u_max"][0] and car["u_max"][0] > 3.0


def test_parameters_reject_a_model_the_prediction_model_does_not_describe():
    model = copy.copy(QuadrotorPlant().model)
    model.actuator_gear[0, 5] *= -1  # rotor 1 spinning the wrong way
    with pytest.raises(ValueError, match="yaw reaction"):
        quadrotor_parameters(model)
    model = copy.copy(QuadrotorPlant().model)
    model.body_ipos[1] = [0.01, 0.0, 0.0]
    with pytest.raises(ValueError, match="inertial frame"):
        quadrotor_parameters(model)


def test_ackermann_inner_wheel_turns_further():
    left, right = ackermann_angles(0.3, 0.26, 0.2)
    assert left > 0.3 > right > 0
    for angle, y in ((left, 0.1), (right, -0.1)):  # both wheel axles meet at the turning centre
        assert 0.26 / np.tan(angle) + y == pytest.approx(0.26 / np.tan(0.3), rel=1e-12)  # 0
    assert ackermann_angles(-0.3, 0.26, 0.2) == pytest.approx((-right, -left), abs=1e-15)


@pytest.mark.parametrize("delta", [0.1, -0.1])
def test_car_approximates_kinematic_bicycle(delta):
    plant = CarPlant()
    x0 = np.array([0.0, 0.0, 0.0, 1.0])
    u = np.array([0.0, delta])
    dt, steps = 0.02, 50
    plant.reset(x0)
    sim = np.array([plant.apply(u, dt) for _ in range(steps)])
    ref = _model_trajectory(bicycle, {"L": plant.params["L"]}, x0, u, dt * np.arange(1, steps + 1))
    err = np.abs(sim - ref)
    pos_err = np.max(np.hypot(err[:, 0], err[:, 1]))
    print(
        f"\ncar vs bicycle over 1 s (v0 = 1 m/s, delta = {delta}): max position error "
        f"{pos_err:.3f} m, max yaw error {np.max(err[:, 2]):.3f} rad, max speed error "
        f"{np.max(err[:, 3]):.3f} m/s; final sim {np.round(sim[-1], 3)}, "
        f"model {np.round(ref[-1], 3)}"
    )
    assert np.all(np.isfinite(sim))
    assert np.sign(sim[-1, 2]) == np.sign(delta) and abs(sim[-1, 2]) > 0.1  # turned that way
    # Physics, not round-off (MuJoCo is deterministic): with no speed loop the car coasts
    # down from 1 to 0.88 m/s, the servos lag and the tyres slip. Measured 0.067 m, 0.056 rad,
    # 0.116 m/s for both signs; bounds at 1.5x.
    assert pos_err < 0.1 and np.max(err[:, 2]) < 0.085 and np.max(err[:, 3]) < 0.18
    # The bicycle driven at the car's own measured speed isolates the steering geometry
    # (wheelbase, Ackermann angles): measured 0.022 m and 0.033 rad (servo lag and slip).
    t = dt * np.arange(steps + 1)
    states = np.vstack([x0, sim])

    def geometry(tt, z):
        v = np.interp(tt, t, states[:, 3])
        return [v * np.cos(z[2]), v * np.sin(z[2]), v * np.tan(delta) / plant.params["L"]]

    ref = solve_ivp(geometry, (0.0, t[-1]), x0[:3], t_eval=t, rtol=1e-10, atol=1e-12).y.T
    assert np.max(np.hypot(*(states[:, :2] - ref[:, :2]).T)) < 0.035
    assert np.max(np.abs(states[:, 2] - ref[:, 2])) < 0.05


def test_actuation_delay_noise_and_disturbances():
    plant = QuadrotorPlant(delay=2)
    up = plant.params["u_max"]
    applied = []
    for _ in range(3):
        plant.apply(up, 0.01)
        applied.append(plant.applied_control)
    assert np.allclose(applied[0], plant.u_idle) and np.allclose(applied[1], plant.u_idle)
    assert np.allclose(applied[2], up)

    noisy = [QuadrotorPlant(noise_std=0.01, rng=7) for _ in range(2)]
    assert np.array_equal(noisy[0].state, noisy[1].state)  # seeded
    # 12 samples of std 0.01: measured 0.013; 5 sigma
    assert 0 < np.max(np.abs(noisy[0].state - noisy[0].true_state)) < 0.05

    def hover_drift(disturbance: Disturbance) -> np.ndarray:
        quad = QuadrotorPlant(disturbance=disturbance)
        for _ in range(25):
            quad.apply(quad.u_idle, 0.02)
        return quad.state[:3] - np.array(quad.default_state[:3])

    assert np.allclose(hover_drift(Disturbance()), 0, atol=1e-12)  # measured 0: exact hover
    assert hover_drift(Disturbance(wind=(0.02, 0.0, 0.0)))[0] > 0.05
    assert hover_drift(Disturbance(payload=0.005))[2] < -0.05

    def launch(scale: float) -> float:
        car = CarPlant(disturbance=Disturbance(friction_scale=scale))
        for _ in range(25):
            car.apply([4.0, 0.0], 0.02)
        return car.state[3]

    assert launch(0.05) < 0.8 * launch(1.0)  # the driven wheels spin on a slippery floor


def test_bad_inputs_raise_clear_errors():
    quad, car = QuadrotorPlant(), CarPlant()
    with pytest.raises(ValueError, match=r"control must have shape \(4,\)"):
        quad.apply(np.zeros(3), 0.01)
    with pytest.raises(ValueError, match=r"control must have shape \(2,\)"):
        car.apply(np.zeros((2, 2)), 0.02)
    with pytest.raises(ValueError, match="control must be finite"):
        car.apply([np.nan, 0.0], 0.02)
    with pytest.raises(ValueError, match=r"state must have shape \(12,\)"):
        quad.reset(np.zeros(4))
    with pytest.raises(ValueError, match="state must be finite"):
        car.reset([0.0, np.nan, 0.0, 0.0])
    with pytest.raises(TypeError, match="state must be numbers"):
        car.reset(["a", 0, 0, 0])
    with pytest.raises(ValueError, match="pitch"):
        quad.reset([0, 0, 1, 0, 0, 0, 0, 1.6, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="multiple of the physics timestep"):
        quad.apply(quad.u_idle, 0.003)
    with pytest.raises(ValueError, match="integrator must be one of"):
        QuadrotorPlant(integrator="leapfrog")
    with pytest.raises(ValueError, match="noise_std"):
        CarPlant(noise_std=[0.1, 0.1])
    quad.apply([1.0, -1.0, 0.1, 0.05], 0.01)
    assert np.allclose(quad.applied_control, [0.15, 0.0, 0.1, 0.05])  # clipped to ctrlrange


def test_render_video_and_image(tmp_path):
    quad = QuadrotorPlant()
    recorder, reason = try_make_recorder(quad.model, tmp_path / "quad.mp4", camera="chase")
    if recorder is None:
        pytest.skip(reason)
    horizon = Polyline(
        np.column_stack([np.linspace(0, 0.3, 10), np.zeros(10), np.ones(10)]),
        rgba=(1.0, 0.2, 0.1, 1.0),
        width=0.004,
    )
    with recorder:
        for _ in range(10):
            quad.apply(quad.u_idle + 0.001, 0.02)
            recorder.capture(quad.data, [horizon])
        image = recorder.snapshot(quad.data, tmp_path / "quad.png", [horizon])
    print(f"\nrender speed at 640x480: {recorder.render_rate:.1f} frames/s")
    with iio2.get_reader(tmp_path / "quad.mp4", format="FFMPEG") as reader:
        assert reader.count_frames() == 10
    png = iio3.imread(tmp_path / "quad.png")
    assert png.shape == (480, 640, 3) and np.array_equal(png, image)
    assert png.std() > 10

    car = CarPlant()
    recorder, reason = try_make_recorder(car.model, tmp_path / "car.gif", camera="top", fps=10)
    assert recorder is not None, reason
    with recorder:
        visible = recorder.capture(car.data)
        car.reset([50.0, 50.0, 0.0, 0.0])  # out of the fixed top camera's view
        empty = recorder.capture(car.data)
        path = Polyline(np.array([[-1.0, 0.0], [1.0, 0.0]]), rgba=(0.0, 1.0, 0.0, 1.0), width=0.02)
        with_path = recorder.render(car.data, [path])
    centre = (slice(200, 280), slice(280, 360))
    car_pixels = np.abs(visible[centre].astype(int) - empty[centre].astype(int)).max(axis=2)
    assert (car_pixels > 40).sum() > 200  # the car covers part of the image centre
    assert with_path[240, 320, 1] > 200 and empty[240, 320, 1] < 150  # the green path is drawn
    assert len(iio3.imread(tmp_path / "car.gif", index=None)) == 2


def test_video_cameras_legend_and_readout():
    from nmpc.sims.runner import LEGEND, scenario_camera
    from nmpc.sims.scenarios import build

    scn = build("drone", "figure8")
    scn.plant.reset(scn.x0)
    frames = {}
    for view in ("chase", "overview", "top"):
        camera = scn.camera if view == "chase" else scenario_camera(scn, view)
        recorder, reason = try_make_recorder(scn.plant.model, camera=camera, legend=LEGEND)
        if recorder is None:
            pytest.skip(reason)
        with recorder:
            plain = recorder.render(scn.plant.data).astype(int)
            ref = recorder.render(scn.plant.data, scn.overlays).astype(int)
            text = recorder.render(scn.plant.data, scn.overlays, [("t", "1.00 s")]).astype(int)
        assert plain.std() > 10  # not blank
        frames[view] = ref
        # the reference path (green) is drawn, and in the fitted views it is all in the frame
        path = np.abs(ref - plain).max(axis=2) > 40
        assert path.sum() > 300
        if view != "chase":
            border = np.r_[path[0], path[-1], path[:, 0], path[:, -1]]
            assert not border.any(), view
        # the readout changes only the top left corner; the legend is in every frame
        changed = np.abs(text - ref).max(axis=2) > 40
        rows, cols = np.nonzero(changed)
        assert changed.sum() > 100 and rows.max() < 120 and cols.max() < 200
        legend = plain[-60:, 10:40]  # the swatches: green above orange
        assert legend[..., 1].max() > 180 and (legend[..., 0] - legend[..., 2]).max() > 150
    for a, b in (("chase", "overview"), ("overview", "top"), ("chase", "top")):
        assert np.abs(frames[a] - frames[b]).mean() > 10, (a, b)
    with pytest.raises(ValueError, match="camera must be one of"):
        scenario_camera(scn, "side")
