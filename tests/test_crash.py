"""Crash and divergence detection (issue 12): each scenario's failure conditions, a forced crash
through the CLI (named, non-zero exit, trace, plot and video up to the crash), and one RMSE
over one named window in the summary and the plot."""

from __future__ import annotations

import re

import imageio.v2 as iio2
import numpy as np
import pytest

from nmpc.cli import main as nmpc_main
from nmpc.mpc import Trace
from nmpc.sims.cli import print_summary
from nmpc.sims.plots import summary_figure
from nmpc.sims.runner import run
from nmpc.sims.scenarios import SCENARIOS, Mismatch, build

HOVER = np.r_[0.0, 0.0, 1.0, np.zeros(9)]


def test_drone_failure_conditions():
    scn = build("drone", "hover")
    assert scn.failure(HOVER) is None
    on_floor = HOVER.copy()
    on_floor[2] = 0.01  # the hull rests on the floor at 0.01 m
    assert scn.failure(on_floor) == ("crashed", "altitude 0.01 m")
    flipped = HOVER.copy()
    flipped[6] = 2.0  # rolled 115 degrees
    assert scn.failure(flipped) == ("flipped", "tilted 115 degrees")
    away = HOVER.copy()
    away[0] = 5.5
    what, detail = scn.failure(away)
    assert what == "left the arena" and "(5.50, 0.00, 1.00) m" in detail


def test_car_failure_conditions():
    circle = build("car", "circle")
    assert circle.failure(np.array([2.3, 0.0, np.pi / 2, 1.0])) is None
    assert circle.failure(np.array([1.0, 0.0, np.pi / 2, 1.0])) == (
        "off the track",
        "1.00 m from the circle (allowed 0.5 m + margin 0.25 m)",
    )
    track = build("car", "track")
    assert track.failure(np.array([0.0, -1.5, 0.0, 1.0])) is None  # on the centre line
    what, _ = track.failure(np.array([0.0, -0.9, 0.0, 1.0]))  # 0.6 m inside the oval
    assert what == "off the track"
    lane = build("car", "lane_change")
    assert lane.failure(np.zeros(4)) is None
    assert lane.failure(np.array([3.0, 1.2, 0.0, 1.0]))[0] == "off the road"
    for vehicle, names in SCENARIOS.items():  # every scenario states its failure conditions
        for name in names:
            scn = build(vehicle, name)
            assert scn.failure(scn.x0) is None, (vehicle, name)


def test_a_forced_crash_is_named_and_the_cli_exits_non_zero_with_its_files(tmp_path, capsys):
    video, plot, trace = tmp_path / "crash.mp4", tmp_path / "crash.png", tmp_path / "crash.npz"
    argv = ["sim", "drone", "--scenario", "hover", "--wind", "0", "0", "-0.5", "--duration", "2"]
    argv += ["--video", str(video), "--plot", str(plot), "--out", str(trace), "-q"]
    assert nmpc_main(argv) == 1  # a 0.5 N downward gust beats the 0.6 N of thrust: it falls
    out = capsys.readouterr().out
    print(out)
    message = re.search(r"FAILED +(crashed at t = (\d+\.\d\d) s: altitude (-?\d\.\d\d) m)", out)
    assert message, out
    t_crash, altitude = float(message.group(2)), float(message.group(3))
    assert 0.0 < t_crash < 2.0 and altitude <= 0.02
    saved = Trace.load(trace)
    assert saved.failure == message.group(1)
    assert saved.t[-1] == pytest.approx(t_crash, abs=0.005) and saved.steps < 40
    assert saved.x_true[-1, 2] <= 0.02 and np.all(saved.x_true[:-1, 2] > 0.02)
    assert plot.is_file() and plot.stat().st_size > 10_000
    if "not written" in out:
        pytest.skip(out.split("not written: ", 1)[1].splitlines()[0])
    with iio2.get_reader(video, format="FFMPEG") as reader:
        assert sum(1 for _ in reader) == saved.steps  # a frame per step, up to the crash


def test_summary_and_plot_report_one_rmse_over_one_window(capsys):
    res = run(build("drone", "figure8", Mismatch(noise={"position": 0.002})), duration=2.0)
    print_summary(res, "multiple_shooting", Mismatch())
    out = capsys.readouterr().out
    rmse, window = res.rmse(), res.window
    assert window == 1.5
    assert f"position RMSE {rmse * 1e3:.3g} mm over t >= 1.5 s" in out
    fig = summary_figure(res.trace, "drone", None, window=window)
    labels = [t.get_text() for ax in fig.axes for lg in [ax.get_legend()] if lg for t in lg.texts]
    assert any(f"RMSE {rmse:.3g} m over t ≥ 1.5 s" in label for label in labels), labels
    # the one function: the trace's tracking RMSE of the true positions over t >= 1.5 s
    sel = res.trace.t >= 1.5 - 1e-9
    e = res.trace.x_true[sel, :3] - res.trace.ref[sel, :3]
    assert rmse == pytest.approx(np.sqrt(np.mean(np.sum(e**2, axis=1))), rel=1e-12)


def test_a_diverging_plant_ends_the_run_with_its_message_when_failures_are_checked():
    from nmpc.mpc import Feedback, ModelPlant, closed_loop
    from nmpc.ocp.problem import OCP

    ocp = OCP("blow-up")
    x = ocp.state("x")
    ocp.control("u")
    ocp.dynamics(x**3)
    ocp.horizon(1.0)
    plant = ModelPlant(ocp, integrator="rk4")
    plant.reset([0.5])
    ctrl = Feedback(lambda x, t: np.zeros(1), 1, 1, 0.5)
    trace = closed_loop(ctrl, plant, steps=40, failure=lambda p: None)
    print(f"\n{trace.failure}")
    assert (
        trace.failure.startswith("diverged at t = ") and "the model plant diverged" in trace.failure
    )
    assert trace.steps < 40 and len(trace.t) == trace.steps + 1
    plant.reset([0.5])
    with pytest.raises(RuntimeError, match="diverged"):  # without a failure check it raises
        closed_loop(ctrl, plant, steps=40)
