"""Plots of closed-loop traces: files are written, panel counts match, bad input is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from nmpc.mpc.plots import component_groups, group_label, plot_trace, split_unit
from nmpc.mpc.trace import Trace
from nmpc.sims.plots import CAR_STATES, plot_car_topdown, plot_drone_3d, summary_figure

PNG = b"\x89PNG\r\n\x1a\n"


def _stats(K: int, rng: np.random.Generator) -> dict:
    """Solver statistics with one failed step (no. 10) and one fallback step (no. 11)."""
    solve = rng.lognormal(np.log(4e-3), 0.3, K)
    solve[10] = 0.08
    success = np.ones(K, dtype=bool)
    success[10] = False
    fallback = np.zeros(K, dtype=bool)
    fallback[11] = True
    return dict(
        solve_time=solve,
        step_time=solve + 1e-3,
        iterations=np.full(K, 5),
        success=success,
        fallback=fallback,
        status=["Solve_Succeeded"] * K,
        cost=np.ones(K),
    )


def car_trace(K: int = 80, N: int = 15, dt: float = 0.05, margins: bool = True) -> Trace:
    """A car converging onto a circle of radius 2, with plans, limits and margins."""
    rng = np.random.default_rng(0)
    R, V = 2.0, 1.5
    w = V / R
    t = dt * np.arange(K + 1)

    def circle(tt: np.ndarray, offset: np.ndarray | float = 0.0) -> np.ndarray:
        r = R + offset
        return np.stack(
            [r * np.cos(w * tt), r * np.sin(w * tt), w * tt + np.pi / 2, np.full_like(tt, V)],
            axis=-1,
        )

    ref = circle(t)
    x = circle(t, 0.3 * np.exp(-t))
    plans = np.stack([circle(t[k] + dt * np.arange(N + 1), 0.3 * np.exp(-t[k])) for k in range(K)])
    u = np.column_stack([np.clip(rng.normal(0, 1.5, K), -3, 3), np.full(K, 0.16)])
    u[:5, 1] = 0.5
    h = np.hypot(x[:, 0], x[:, 1] - 2.0) - 0.2  # outside the disc obstacle at (0, 2)
    m = np.column_stack([h, np.full(K + 1, np.inf), 1.0 + 0.1 * np.sin(t)]) if margins else None
    return Trace(
        t=t,
        x=x,
        u=u,
        ref=ref,
        plans=plans,
        plan_t=t[:K, None] + dt * np.arange(N + 1),
        margins=m,
        state_names=list(CAR_STATES),
        control_names=["a [m/s^2]", "delta [rad]"],
        u_lb=np.array([-3.0, -0.5]),
        u_ub=np.array([3.0, 0.5]),
        **_stats(K, rng),
    )


def drone_trace(K: int = 100, N: int = 10, dt: float = 0.05) -> Trace:
    """A quadrotor on a helix (unnamed states), with plans and a position-only reference."""
    rng = np.random.default_rng(1)

    def helix(tt: np.ndarray) -> np.ndarray:
        out = np.zeros((len(tt), 12))
        out[:, 0], out[:, 1], out[:, 2] = np.cos(tt), np.sin(tt), 0.2 * tt + 0.5
        out[:, 3], out[:, 4], out[:, 5] = -np.sin(tt), np.cos(tt), 0.2
        out[:, 6:9] = 0.05 * np.sin(np.outer(tt, [1.0, 1.3, 0.4]))
        out[:, 9:12] = 0.2 * np.cos(np.outer(tt, [1.0, 1.3, 0.4]))
        return out

    t = dt * np.arange(K + 1)
    x = helix(t) + rng.normal(0, 0.01, (K + 1, 12))
    plans = np.stack([helix(t[k] + dt * np.arange(N + 1)) for k in range(K)])
    u = np.clip(0.066 + rng.normal(0, 0.01, (K, 4)), 0.0, 0.15)
    return Trace(
        t=t,
        x=x,
        u=u,
        ref=helix(t)[:, :3],
        plans=plans,
        u_lb=np.zeros(4),
        u_ub=np.full(4, 0.15),
        **_stats(K, rng),
    )


def _has_line(ax, x, y, z=None) -> bool:
    """Whether ``ax`` draws a line through exactly these points (3D: with z as well)."""
    for line in ax.get_lines():
        if z is None:
            data = (line.get_xdata(), line.get_ydata())
        else:
            data = line.get_data_3d()
        want = (x, y) if z is None else (x, y, z)
        if all(np.shape(d) == np.shape(w) for d, w in zip(data, want, strict=True)) and all(
            np.array_equal(np.asarray(d, float), np.asarray(w, float))
            for d, w in zip(data, want, strict=True)
        ):
            return True
    return False


def _has_stairs(ax, values, edges) -> bool:
    """Whether ``ax`` draws held steps of ``values`` over ``edges``."""
    return any(
        np.array_equal(p.get_data().values, values) and np.array_equal(p.get_data().edges, edges)
        for p in ax.patches
        if hasattr(p, "get_data")
    )


def _png(path) -> None:
    data = path.read_bytes()
    assert len(data) > 10_000 and data.startswith(PNG)


def test_units_and_groups():
    assert split_unit("px [m]") == ("px", "m")
    assert split_unit("vz") == ("vz", "m/s")
    assert split_unit("x[3]") == ("x[3]", None)
    names = ["px", "py", "pz", "vx", "vy", "vz", "phi", "theta", "psi", "p", "q", "r"]
    assert component_groups(names, True, 3) == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 10, 11]]
    assert component_groups(names[:4], False, 3) == [[0], [1], [2], [3]]
    assert group_label(["vx", "vy", "vz"]) == "velocity [m/s]"
    assert group_label(["a [m/s^2]"]) == "a [m/s²]"


def test_plot_trace_car(tmp_path):
    tr = car_trace()
    fig = plot_trace(tr, tmp_path / "car.png", title="car")
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 4 + 2 + 1 + 1  # states, controls, margins, solve time
    ax = fig.axes
    for i in range(4):  # each state and its reference against time, in its own panel
        assert _has_line(ax[i], tr.t, tr.x[:, i]) and _has_line(ax[i], tr.t, tr.ref[:, i])
        assert not _has_line(ax[i], tr.t, tr.x[:, (i + 1) % 4])
    for j in range(2):  # the applied controls held over each step, the limits dashed
        assert _has_stairs(ax[4 + j], tr.u[:, j], tr.t)
        assert _has_line(ax[4 + j], [0, 1], [tr.u_lb[j]] * 2)
        assert _has_line(ax[4 + j], [0, 1], [tr.u_ub[j]] * 2)
    # the margins (the all-infinite column dropped) and their minimum
    assert _has_line(ax[6], tr.t, tr.margins[:, 0])
    assert _has_line(ax[6], tr.t, np.minimum(tr.margins[:, 0], tr.margins[:, 2]))
    # solve and step times in ms per step; the failed step 10 is marked
    assert _has_line(ax[7], tr.t[:-1], 1e3 * tr.solve_time)
    assert _has_line(ax[7], tr.t[:-1], 1e3 * tr.step_time)
    assert _has_line(ax[7], tr.t[[10]], 1e3 * tr.solve_time[[10]])
    assert f"tracking RMSE {tr.tracking_rmse():.3g}" in plot_trace(tr)._suptitle.get_text()
    _png(tmp_path / "car.png")
    assert len(plot_trace(car_trace(margins=False)).axes) == 4 + 2 + 1


def test_plot_trace_drone_groups_states(tmp_path):
    tr = drone_trace()
    fig = plot_trace(tr, tmp_path / "drone.png")
    assert len(fig.axes) == 4 + 1 + 1  # 4 groups of 3 states, the 4 thrusts, solve time
    for i in range(12):  # state i in panel i // 3; references for the positions only
        assert _has_line(fig.axes[i // 3], tr.t, tr.x[:, i])
        assert not _has_line(fig.axes[(i // 3 + 1) % 4], tr.t, tr.x[:, i])
    assert all(_has_line(fig.axes[0], tr.t, tr.ref[:, i]) for i in range(3))
    assert all(_has_stairs(fig.axes[4], tr.u[:, j], tr.t) for j in range(4))
    _png(tmp_path / "drone.png")


def test_car_topdown(tmp_path):
    track = [
        np.column_stack([r * np.cos(a), r * np.sin(a)])
        for r in (1.5, 2.5)
        for a in [np.linspace(0, 2 * np.pi, 100)]
    ]
    fig = plot_car_topdown(
        car_trace(),
        tmp_path / "top.png",
        track=track,
        obstacles=[(0.0, 2.0, 0.2), (-2.0, 0.0, 0.15)],
    )
    assert len(fig.axes) == 1
    tr = car_trace()
    top = fig.axes[0]
    assert _has_line(top, tr.x[:, 0], tr.x[:, 1]) and _has_line(top, tr.ref[:, 0], tr.ref[:, 1])
    assert _has_line(top, track[0][:, 0], track[0][:, 1])
    _png(tmp_path / "top.png")
    no_ref = dataclasses.replace(car_trace(), ref=None, plans=None)
    assert len(plot_car_topdown(no_ref).axes) == 1


def test_drone_3d(tmp_path):
    obstacles = [
        (0.0, 1.0, 1.2, 0.15),
        {"center": (-1.0, 0.0), "radius": 0.1, "z": (0, 2)},
        (1.0, -0.5, 0.1),
    ]
    gates = [
        ((1.0, 0.0, 0.5), np.pi / 2, 0.4),
        {"center": (-1.0, 0.0, 1.1), "normal": (0, -1, 0), "size": (0.5, 0.3)},
    ]
    fig = plot_drone_3d(drone_trace(), tmp_path / "d3.png", obstacles=obstacles, gates=gates)
    assert len(fig.axes) == 1 and fig.axes[0].name == "3d"
    tr = drone_trace()
    assert _has_line(fig.axes[0], tr.x[:, 0], tr.x[:, 1], tr.x[:, 2])
    assert _has_line(fig.axes[0], tr.ref[:, 0], tr.ref[:, 1], tr.ref[:, 2])
    _png(tmp_path / "d3.png")


def test_summary_figures(tmp_path):
    fig = summary_figure(car_trace(), "car", tmp_path / "car.png", obstacles=[(0, 2, 0.2)])
    assert len(fig.axes) == 1 + 1 + 2 + 1  # view, error, a, delta, solve time
    _png(tmp_path / "car.png")
    gates = [((1, 0, 0.5), 0, 0.4)]
    fig = summary_figure(drone_trace(), "drone", tmp_path / "drone.png", gates=gates)
    assert len(fig.axes) == 1 + 1 + 1 + 1  # view, error, thrusts, solve time
    _png(tmp_path / "drone.png")
    no_stats = dataclasses.replace(
        drone_trace(),
        ref=None,
        solve_time=np.zeros(0),
        step_time=np.zeros(0),
        success=np.zeros(0, dtype=bool),
    )
    assert len(summary_figure(no_stats, "drone", None).axes) == 4


def _reference_over_path(ax, path: np.ndarray, ref: np.ndarray) -> bool:
    """Whether the reference is drawn after (on top of) the translucent path."""
    lines = ax.get_lines()
    labels = [line.get_label() for line in lines]
    i, j = labels.index("path"), labels.index("reference")

    def y(line) -> np.ndarray:
        return line.get_data_3d()[1] if hasattr(line, "get_data_3d") else line.get_ydata()

    assert np.array_equal(y(lines[i]), path) and np.array_equal(y(lines[j]), ref)
    return j > i and lines[i].get_alpha() < 1 and lines[j].get_zorder() >= lines[i].get_zorder()


def test_the_drone_view_shows_the_reference_and_obstacles_at_equal_scales(tmp_path):
    tr = drone_trace()
    pillar = {"center": (0.5, 0.0), "radius": 0.2, "z": (0.0, 2.0)}
    fig = summary_figure(tr, "drone", tmp_path / "d.png", obstacles=[pillar])
    view = next(ax for ax in fig.axes if ax.name == "3d")
    assert not view.computed_zorder  # drawn in call order: the reference stays visible
    assert _reference_over_path(view, tr.x[:, 1], tr.ref[:, 1])
    top = next(ax for ax in fig.axes if ax.get_title().startswith("top view"))
    assert len(fig.axes) == 5  # 3-D view, top view, error, thrusts, solve time
    fig.canvas.draw()
    # equal scales: a metre is as long across as up the page (the pillar is a circle)
    (x0, y0), (x1, y1) = top.transData.transform([(0, 0), (1, 1)])
    assert x1 - x0 == pytest.approx(y1 - y0, rel=1e-6)
    disc = next(p for p in top.patches if isinstance(p, Circle))
    assert tuple(disc.center) == (0.5, 0.0) and disc.radius == 0.2
    assert _has_line(top, tr.x[:, 0], tr.x[:, 1])
    _png(tmp_path / "d.png")


def test_a_road_is_drawn_across_the_page_fitted_to_it(tmp_path):
    """A 12 m road of 1.2 m: the top view spans the figure, at equal scales, and its
    y-range is the road's, not a square box around it."""
    K = 80
    tr = car_trace(K=K)
    x = np.zeros((K + 1, 4))
    x[:, 0] = np.linspace(0.0, 12.0, K + 1)
    x[:, 1] = 0.35 * np.exp(-((x[:, 0] - 5.0) ** 2))
    tr = dataclasses.replace(tr, x=x, ref=np.column_stack([x[:, 0], 0 * x[:, 0]]), plans=None)
    road = [np.array([[-1.0, y], [12.0, y]]) for y in (-0.3, 0.9)]
    fig = summary_figure(tr, "car", tmp_path / "road.png", track=road, obstacles=[(5, 0, 0.2)])
    fig.canvas.draw()
    view = fig.axes[0]
    assert view.get_title() == "top view"
    box = view.get_position()
    assert box.width > 0.9 and box.height < 0.3  # across the page, a strip
    (x0, y0), (x1, y1) = view.transData.transform([(0, 0), (1, 1)])
    assert x1 - x0 == pytest.approx(y1 - y0, rel=1e-6)
    lo, hi = view.get_ylim()
    print(f"\nroad strip y-range {hi - lo:.3g} m")
    # the road is 1.2 m wide; the strip shows measured 1.55 m (margins), not ~13 m
    assert hi - lo < 2.5 and lo <= -0.3 and hi >= 0.9
    assert _reference_over_path(view, x[:, 1], 0 * x[:, 0])
    _png(tmp_path / "road.png")


def test_bad_input():
    car, drone = car_trace(), drone_trace()
    with pytest.raises(ValueError, match="car trace"):
        plot_car_topdown(drone)
    with pytest.raises(ValueError, match="drone trace"):
        plot_drone_3d(car)
    with pytest.raises(ValueError, match="unknown kind"):
        summary_figure(car, "boat", None)
    with pytest.raises(ValueError, match="no steps"):
        plot_trace(Trace(t=np.zeros(1), x=np.zeros((1, 4)), u=np.zeros((0, 2))))
    with pytest.raises(ValueError, match="times and states"):
        plot_trace(dataclasses.replace(car, t=car.t[:-1]))
    with pytest.raises(ValueError, match="names"):
        plot_trace(dataclasses.replace(car, state_names=["px", "py"]))
    with pytest.raises(ValueError, match="obstacle 0"):
        plot_car_topdown(car, obstacles=[(0.0, 0.0, -1.0)])
    with pytest.raises(ValueError, match="obstacle 0"):
        plot_drone_3d(drone, obstacles=[(1.0, 2.0)])
    with pytest.raises(ValueError, match="gate 0"):
        plot_drone_3d(drone, gates=[((0, 0, 1), (0, 0, 0), 0.5)])
    with pytest.raises(ValueError, match="track boundary 0"):
        plot_car_topdown(car, track=[np.zeros((5, 3))])
