"""Closed-loop NMPC scenarios in MuJoCo: what issue 4 requires the quadrotor and the car to do."""

from __future__ import annotations

import dataclasses

import imageio.v2 as iio2
import imageio.v3 as iio3
import numpy as np
import pytest

from nmpc.cli import SCENARIO_NAMES
from nmpc.cli import main as nmpc_main
from nmpc.mpc import Trace
from nmpc.sims import cli
from nmpc.sims.plants import QuadrotorPlant
from nmpc.sims.render import VIDEO_FORMATS, try_make_recorder
from nmpc.sims.runner import Run, frame_overlays, prediction_error, run
from nmpc.sims.scenarios import DEFAULT_SCENARIO, SCENARIOS, build, stadium_path

# Closed loops in MuJoCo: the physics is deterministic, but Ipopt's iterates (and so the
# applied controls) may differ in the last digits across platforms and BLAS builds, which a
# closed loop amplifies; bounds are 3x the measured figures.
#: the figure-eight position RMSE bound for every transcription (measured 1.8 mm)
FIGURE8_RMSE = 0.0055
#: the car circle's position RMSE at 1.5 m/s over one lap after t = 4 s (measured 3.2 mm;
#: issue 4 required 5 cm)
CIRCLE_RMSE = 0.01


@pytest.fixture(scope="module")
def hover() -> Run:
    return run(build("drone", "hover"))


@pytest.fixture(scope="module")
def circle() -> Run:
    return run(build("car", "circle"))


def test_hover_recovers_from_a_half_metre_offset_within_5_cm_and_holds(hover):
    scn, tr, x = hover.scenario, hover.trace, hover.true_x
    target = scn.reference(tr.t[:1])[0, :3]
    err = np.linalg.norm(x[:, :3] - target, axis=1)
    assert err[0] == pytest.approx(0.5, abs=1e-12)  # the start offset: measured 0
    settled = hover.outcome["settled within 5 cm at [s]"]
    print(
        f"\nhover: within 5 cm from t = {settled:.2f} s to the end ({tr.t[-1]:.1f} s), "
        f"final error {err[-1] * 1e3:.3f} mm, solve time median "
        f"{np.median(tr.solve_time) * 1e3:.1f} ms"
    )
    assert settled <= 1.5 and tr.t[-1] - settled >= 2.0
    # measured 4.1e-5 m with the default EKF (estimating d and the thrust gain k); 10x
    assert np.all(err[tr.t >= settled] < 0.05) and err[-1] < 4e-4
    assert not tr.fallback.any()


@pytest.mark.parametrize("method", ["multiple_shooting", "collocation:degree=3,scheme=radau"])
def test_figure8_is_tracked_at_speed(method):
    scn = build("drone", "figure8")
    res = run(scn, method, duration=scn.window + 4.0)  # the speed ramp, then one 4 s lap
    s = res.trace.summary()
    print(
        f"\nfigure8 with {method}: position RMSE {res.rmse() * 1e3:.2f} mm over t >= "
        f"{scn.window} s at up to {res.outcome['peak speed [m/s]']:.2f} m/s; solve time "
        f"median {s['solve_time_median'] * 1e3:.1f} ms, p95 {s['solve_time_p95'] * 1e3:.1f} ms, "
        f"iterations median {s['iterations_median']:.0f}"
    )
    assert res.outcome["peak speed [m/s]"] > 2.0
    assert res.rmse() < FIGURE8_RMSE
    assert s["failed_steps"] == 0


def test_car_tracks_the_circle_at_1_5_m_per_s_within_5_cm(circle):
    tr, scn = circle.trace, circle.scenario
    lap = tr.t >= scn.window
    print(
        f"\ncar circle: position RMSE {circle.rmse() * 1e3:.2f} mm over t in [{scn.window}, "
        f"{tr.t[-1]:.1f}] s (one lap), {circle.outcome}; whole run including the start 0.3 m "
        f"off the circle at rest: {tr.tracking_rmse([0, 1]) * 1e3:.0f} mm"
    )
    assert tr.t[-1] - scn.window >= 2 * np.pi * 2.0 / 1.5 - 1e-9  # a whole lap in the window
    assert np.mean(circle.true_x[lap, 3]) == pytest.approx(1.5, abs=7e-3)  # measured 2.3e-3
    assert circle.rmse() < CIRCLE_RMSE
    assert tr.summary()["failed_steps"] == 0


def test_car_completes_a_lap_of_the_track_without_leaving_it():
    scn = build("car", "track")
    res = run(scn)
    half_width = res.outcome["track half-width [m]"]
    centre = stadium_path(2.0, 1.5)
    line = centre.polyline(0.0, centre.length, 6000)
    x = res.true_x  # the true plant states, checked against the centre line polyline
    L = scn.plant.params["L"]
    worst = 0.0
    for ahead in (0.0, L):  # rear and front axle centres
        p = x[:, :2] + ahead * np.column_stack([np.cos(x[:, 2]), np.sin(x[:, 2])])
        dist = np.min(np.linalg.norm(p[:, None, :] - line[None, :, :], axis=2), axis=1)
        worst = max(worst, float(dist.max()) + 0.12)  # + half the width over the tyres
    heading_turned = (x[-1, 2] - x[0, 2]) / (2 * np.pi)
    print(
        f"\ncar track: {res.outcome['laps completed']:.2f} laps at "
        f"{np.max(x[:, 3]):.2f} m/s peak, tyres at most {worst:.3f} m from the centre line "
        f"(half-width {half_width} m), max constraint violation "
        f"{res.trace.max_violation():.2g}"
    )
    assert res.outcome["laps completed"] >= 1.0 and heading_turned >= 1.0
    assert worst <= half_width
    assert res.trace.summary()["failed_steps"] == 0


def test_constraint_scenarios_keep_clear_of_the_obstacles():
    pillar = run(build("drone", "obstacle"))
    lane = run(build("car", "lane_change"))
    print(f"\ndrone obstacle: {pillar.outcome}\ncar lane change: {lane.outcome}")
    assert pillar.outcome["min distance to the pillar [m]"] > 0.05
    assert pillar.outcome["final error [m]"] < 1e-5  # measured 2.6e-6
    assert lane.outcome["min footprint clearance to the obstacle [m]"] > 0.0
    assert lane.outcome["tyres on the road"] == 1.0
    assert lane.outcome["max lateral displacement [m]"] > 0.2
    assert lane.outcome["final lateral error [m]"] < 7e-5  # measured 2.2e-5


def test_model_versus_mujoco_prediction_error_over_one_second(hover, circle):
    quad, car = prediction_error(hover), prediction_error(circle)
    car_d = prediction_error(
        circle, params=circle.estimator.model.parameters(circle.trace.x_hat[-1])
    )
    exact = dataclasses.replace(hover.scenario, plant=QuadrotorPlant(integrator="rk4"))
    rk4 = prediction_error(run(exact))
    print(
        f"\nmodel vs MuJoCo, position error after {quad['horizon']:.2g} s of the applied "
        f"controls (median / max over windows):\n"
        f"  quadrotor, MuJoCo implicitfast 2 ms: {quad['position_median'] * 1e3:.3f} / "
        f"{quad['position_max'] * 1e3:.3f} mm\n"
        f"  quadrotor, MuJoCo RK4 2 ms:          {rk4['position_median'] * 1e3:.1e} / "
        f"{rk4['position_max'] * 1e3:.1e} mm\n"
        f"  car, nominal bicycle:                {car['position_median'] * 1e3:.1f} / "
        f"{car['position_max'] * 1e3:.1f} mm\n"
        f"  car, bicycle with the estimated d:   {car_d['position_median'] * 1e3:.1f} / "
        f"{car_d['position_max'] * 1e3:.1f} mm"
    )
    # the exact configuration (MuJoCo's RK4 at 2 ms): measured 1.0e-7 m; 10x
    assert rk4["position_max"] < 1e-6
    # implicitfast against the RK4 model: measured 1.6e-4 m; the rest is physics, measured
    # figures 2-3x (deterministic, but the closed loop's controls carry Ipopt's last digits)
    assert quad["position_median"] < 5e-4
    assert 0.05 < car["position_median"] < 0.2  # the kinematic model: measured 0.101 m
    assert car_d["position_median"] < car["position_median"] / 5  # measured a factor 9.6


def test_cli_writes_summary_video_plot_and_trace(tmp_path, capsys):
    video, plot, trace = tmp_path / "hover.mp4", tmp_path / "hover.png", tmp_path / "hover.npz"
    argv = [
        "sim",
        "drone",
        "--scenario",
        "hover",
        "--method",
        "collocation",
        "-N",
        "20",
        "--duration",
        "1.5",
        "--video",
        str(video),
        "--plot",
        str(plot),
        "--out",
        str(trace),
        "-q",
    ]
    assert nmpc_main(argv) == 0
    out = capsys.readouterr().out
    print(out)
    for key in (
        "tracking",
        "position RMSE",
        "max violation",
        "median",
        "p95",
        "failed steps",
        "fallback steps",
        "model error",
        "plot",
        "trace",
    ):
        assert key in out
    assert plot.is_file() and iio3.imread(plot).std() > 10
    saved = Trace.load(trace)
    assert saved.steps == 30
    if "not written" in out:
        pytest.skip(out.split("not written: ", 1)[1].splitlines()[0])
    with iio2.get_reader(video, format="FFMPEG") as reader:
        frames = [frame for frame in reader]
    assert len(frames) == 30

    # the last frame shows the drone: compare it with renders of the final state and its
    # overlays, with and without the vehicle's geoms
    scn = build("drone", "hover")
    plant = scn.plant
    plant.reset(saved.x[-1])
    overlays = frame_overlays(scn, saved.plans[-1])
    recorder, reason = try_make_recorder(plant.model, camera=scn.camera)
    assert recorder is not None, reason
    with recorder:
        with_drone = recorder.render(plant.data, overlays).astype(int)
        plant.model.geom_rgba[plant.model.geom_bodyid == plant.body_id, 3] = 0.0
        without = recorder.render(plant.data, overlays).astype(int)
    mask = np.abs(with_drone - without).max(axis=2) > 40
    last = frames[-1].astype(int)
    closer = (np.abs(last - with_drone).sum(axis=2) < np.abs(last - without).sum(axis=2))[mask]
    print(
        f"drone covers {mask.sum()} pixels; the video frame matches it at "
        f"{closer.mean():.0%} of them"
    )
    assert mask.sum() > 500 and closer.mean() > 0.8


def test_cli_completes_and_says_why_when_no_renderer_can_be_made(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(
        "nmpc.sims.render.try_make_recorder", lambda *a, **k: (None, "no OpenGL context (test)")
    )
    argv = ["sim", "car", "--duration", "0.5", "--video", str(tmp_path / "car.gif"), "-q"]
    assert nmpc_main(argv) == 0
    out = capsys.readouterr().out
    assert "video       not written: no OpenGL context (test)" in out
    assert "over 0.5 s of the applied controls" in out  # a run shorter than the 1 s window
    assert not (tmp_path / "car.gif").exists()


def test_cli_names_the_registered_scenarios_and_formats():
    assert {v: set(n) for v, n in SCENARIO_NAMES.items()} == {
        v: set(n) for v, n in SCENARIOS.items()
    }
    assert {v: n[0] for v, n in SCENARIO_NAMES.items()} == DEFAULT_SCENARIO
    assert cli.VIDEO_FORMATS == VIDEO_FORMATS


def test_cli_rejects_unknown_scenarios_and_formats(capsys):
    assert nmpc_main(["sim", "car", "--scenario", "figure8", "-q"]) == 2
    assert "unknown car scenario 'figure8'" in capsys.readouterr().err
    assert nmpc_main(["sim", "car", "--video", "out.avi", "-q"]) == 2
    assert "--video must end in one of" in capsys.readouterr().err
