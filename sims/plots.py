"""Spatial plots of closed-loop car and quadrotor runs, and the one-page summary the CLI writes.

``plot_car_topdown`` draws a kinematic-bicycle trace (x = [px, py, psi, v]) from above,
``plot_drone_3d`` a quadrotor trace (x = [px, py, pz, vx, vy, vz, phi, theta, psi, p, q, r])
in 3-D, both with the reference path, a few predicted horizons, start/end markers and the
scenery; ``summary_figure`` puts that view next to the tracking error, the controls against
their limits and the solve times. Like ``mpc.plots`` this uses ``matplotlib.figure.Figure``
directly (no ``pyplot``, no window); files are rendered with Agg.

Scenery specifications:

* car ``track``: a list of (M, 2) boundary polylines; ``obstacles``: a list of discs (cx, cy, r).
* drone ``obstacles``: spheres ``(cx, cy, cz, r)`` or ``{"center": (cx, cy, cz), "radius": r}``,
  and vertical cylinders ``(cx, cy, r)`` or ``{"center": (cx, cy), "radius": r, "z": (z0, z1)}``
  (``z`` defaults to the height range of the path and the reference).
* drone ``gates``: ``(center, heading, size)`` or ``{"center": ..., "yaw" | "normal": ...,
  "size": ...}``: a rectangular frame at ``center`` (x, y, z) crossed along the unit normal,
  given as a 3-vector or as a yaw angle (rad, normal (cos yaw, sin yaw, 0)); ``size`` is the side
  of a square or (width, height) in m.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from matplotlib.ticker import MaxNLocator

from nmpc.mpc.plots import (
    check_trace,
    component_groups,
    default_title,
    draw_controls,
    draw_solve_time,
    failure_masks,
    save,
    split_unit,
)
from nmpc.mpc.trace import Trace
from nmpc.ocp import models

CAR_STATES = list(models.BICYCLE_LABELS.states)
CAR_CONTROLS = list(models.BICYCLE_LABELS.controls)
DRONE_STATES = list(models.QUADROTOR_LABELS.states)
DRONE_CONTROLS = list(models.QUADROTOR_LABELS.controls)

#: kind -> (state layout, default state names, default control names, position dimension)
KINDS: dict[str, tuple[str, list[str], list[str], int]] = {
    "car": ("x = [px, py, psi, v]", CAR_STATES, CAR_CONTROLS, 2),
    "drone": (
        "x = [px, py, pz, vx, vy, vz, phi, theta, psi, p, q, r]",
        DRONE_STATES,
        DRONE_CONTROLS,
        3,
    ),
}

_PATH, _REF, _PLAN, _OBST, _GATE = "C0", "k", "tab:orange", "0.55", "tab:purple"


@dataclass(frozen=True)
class _Sphere:
    center: np.ndarray
    radius: float


@dataclass(frozen=True)
class _Cylinder:
    center: np.ndarray
    radius: float
    z: tuple[float, float] | None


@dataclass(frozen=True)
class _Gate:
    center: np.ndarray
    normal: np.ndarray
    size: tuple[float, float]


def _prepared(trace: Trace, kind: str, what: str) -> Trace:
    """The checked trace of ``kind``, with the kind's default names where it has no units."""
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}; choose from {sorted(KINDS)}")
    check_trace(trace)
    layout, states, controls, _ = KINDS[kind]
    if trace.x.shape[1] != len(states) or trace.u.shape[1] != len(controls):
        raise ValueError(
            f"{what} needs a {kind} trace with {layout} (nx = {len(states)}) and "
            f"nu = {len(controls)}, got nx = {trace.x.shape[1]}, nu = {trace.u.shape[1]}"
        )

    def named(names: list[str], defaults: list[str]) -> list[str]:
        if any(split_unit(n)[1] for n in names):
            return names
        return defaults

    return dataclasses.replace(
        trace,
        x=trace.x if trace.x_true is None else trace.x_true,  # draw where the vehicle really was
        state_names=named(trace.state_names, states),
        control_names=named(trace.control_names, controls),
    )


def _ref_positions(trace: Trace, d: int) -> np.ndarray | None:
    """The reference positions (K+1, d), or ``None`` if the reference does not cover them."""
    if trace.ref is None or trace.ref.shape[1] < d:
        return None
    return trace.ref[:, :d]


def _plan_steps(trace: Trace, horizons: int) -> np.ndarray:
    """Indices of up to ``horizons`` evenly spaced steps whose predictions are drawn."""
    if trace.plans is None or horizons < 1:
        return np.zeros(0, dtype=int)
    return np.unique(np.linspace(0, len(trace.plans) - 1, horizons).round().astype(int))


def _vector(value: object, n: int, what: str) -> np.ndarray:
    """``value`` as a finite float vector of ``n`` entries."""
    a = np.asarray(value, dtype=float).ravel()
    if a.size != n or not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be {n} finite numbers, got {value!r}")
    return a


def _radius(value: object, what: str) -> float:
    r = float(value)
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"{what} radius must be positive, got {value!r}")
    return r


def _discs(obstacles: Sequence[Sequence[float]] | None) -> list[tuple[np.ndarray, float]]:
    """Car obstacles as (centre (2,), radius)."""
    out = []
    for k, ob in enumerate(obstacles or ()):
        cx, cy, r = _vector(ob, 3, f"car obstacle {k} (cx, cy, r)")
        out.append((np.array([cx, cy]), _radius(r, f"car obstacle {k}")))
    return out


def _solids(obstacles: Sequence[object] | None) -> list[_Sphere | _Cylinder]:
    """Drone obstacles parsed from tuples or dicts (see the module docstring)."""
    out: list[_Sphere | _Cylinder] = []
    for k, ob in enumerate(obstacles or ()):
        what = f"drone obstacle {k}"
        if isinstance(ob, dict):
            unknown = set(ob) - {"center", "radius", "z"}
            if unknown or "center" not in ob or "radius" not in ob:
                raise ValueError(f"{what} needs keys center, radius (and z), got {sorted(ob)}")
            c = np.asarray(ob["center"], dtype=float).ravel()
            r, z = ob["radius"], ob.get("z")
        else:
            v = np.asarray(ob, dtype=float).ravel()
            c, r, z = v[:-1], (v[-1] if v.size else np.nan), None
        if c.size == 3 and z is None:
            out.append(_Sphere(_vector(c, 3, f"{what} centre"), _radius(r, what)))
        elif c.size == 2:
            zz = None if z is None else tuple(_vector(z, 2, f"{what} z range"))
            out.append(_Cylinder(_vector(c, 2, f"{what} centre"), _radius(r, what), zz))
        else:
            raise ValueError(
                f"{what} must be a sphere (cx, cy, cz, r) or a cylinder (cx, cy, r), got {ob!r}"
            )
    return out


def _gates(gates: Sequence[object] | None) -> list[_Gate]:
    """Gates parsed from ``(center, heading, size)`` tuples or dicts (see the module docstring)."""
    out = []
    for k, g in enumerate(gates or ()):
        what = f"gate {k}"
        if isinstance(g, dict):
            heading = g.get("normal", g.get("yaw"))
            if "center" not in g or "size" not in g or heading is None:
                raise ValueError(f"{what} needs keys center, yaw or normal, size; got {sorted(g)}")
            center, size = g["center"], g["size"]
        else:
            try:
                center, heading, size = g
            except (TypeError, ValueError) as err:
                msg = f"{what} must be (center, yaw or normal, size), got {g!r}"
                raise ValueError(msg) from err
        h = np.asarray(heading, dtype=float).ravel()
        if h.size == 1:
            h = np.array([np.cos(h[0]), np.sin(h[0]), 0.0])
        n = _vector(h, 3, f"{what} normal")
        if np.linalg.norm(n) < 1e-9:
            raise ValueError(f"{what} normal must be non-zero")
        s = np.asarray(size, dtype=float).ravel()
        wh = _vector(np.repeat(s, 2) if s.size == 1 else s, 2, f"{what} size")
        if np.any(wh <= 0):
            raise ValueError(f"{what} size must be positive, got {size!r}")
        out.append(
            _Gate(
                _vector(center, 3, f"{what} centre"),
                n / np.linalg.norm(n),
                (float(wh[0]), float(wh[1])),
            )
        )
    return out


def _gate_frame(g: _Gate) -> np.ndarray:
    """The closed (5, 3) outline of a gate."""
    side = np.cross([0.0, 0.0, 1.0], g.normal)
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1.0, 0, 0])
    up = np.cross(g.normal, side)
    w, h = g.size[0] / 2, g.size[1] / 2
    corners = [(-w, -h), (w, -h), (w, h), (-w, h), (-w, -h)]
    return np.array([g.center + a * side + b * up for a, b in corners])


def _draw_topdown(
    ax: Axes,
    trace: Trace,
    track: Sequence[np.ndarray] | None = None,
    obstacles: Sequence[Sequence[float]] | None = None,
    horizons: int = 8,
    legend_below: bool = False,
) -> None:
    """The xy path, reference, predicted horizons, markers and scenery on 'ax', at equal
    scales; 'legend_below' puts the legend under a flat view instead of on it."""
    for k, line in enumerate(track or ()):
        pts = np.asarray(line, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"track boundary {k} must be an (M >= 2, 2) polyline, got {pts.shape}")
        ax.plot(
            pts[:, 0], pts[:, 1], color="0.35", lw=1.6, label="track boundary" if k == 0 else None
        )
    for k, (c, r) in enumerate(_discs(obstacles)):
        ax.add_patch(
            Circle(
                c,
                r,
                facecolor=_OBST,
                edgecolor="0.3",
                alpha=0.5,
                hatch="//",
                label="obstacle" if k == 0 else None,
            )
        )
    ref = _ref_positions(trace, 2)
    for k, i in enumerate(_plan_steps(trace, horizons)):
        plan = trace.plans[i]
        ax.plot(
            plan[:, 0],
            plan[:, 1],
            color=_PLAN,
            lw=0.9,
            alpha=0.85,
            label="predicted horizons" if k == 0 else None,
        )
        ax.plot(plan[0, 0], plan[0, 1], ".", color=_PLAN, ms=4)
    x = trace.x
    ax.plot(x[:, 0], x[:, 1], color=_PATH, lw=3.0, alpha=0.5, label="path")
    if ref is not None:  # on top of the path, which would hide it where it tracks well
        ax.plot(ref[:, 0], ref[:, 1], color=_REF, ls="--", lw=1.1, label="reference")
    failed, _ = failure_masks(trace)
    if failed.any():
        ax.plot(
            x[:-1][failed, 0],
            x[:-1][failed, 1],
            "x",
            color="tab:red",
            ms=7,
            mew=1.6,
            label="failed step",
        )
    ax.plot(*x[0, :2], "o", color="tab:green", ms=8, mec="k", label="start")
    ax.plot(*x[-1, :2], "s", color="tab:red", ms=7, mec="k", label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if legend_below:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=8, fontsize=8)
    else:
        ax.legend(loc="best", fontsize=8, framealpha=0.85)


def _equalish(ax: Axes, pts: np.ndarray, flattest: float = 0.25) -> None:
    """Limits around ``pts`` with equal scales, except that no axis box is shorter than
    ``flattest`` times the longest (so nearly planar flights stay legible)."""
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    span = np.maximum(span, max(flattest * span.max(), 1e-3)) * 1.08
    mid = (lo + hi) / 2
    ax.set_xlim(mid[0] - span[0] / 2, mid[0] + span[0] / 2)
    ax.set_ylim(mid[1] - span[1] / 2, mid[1] + span[1] / 2)
    ax.set_zlim(mid[2] - span[2] / 2, mid[2] + span[2] / 2)
    ax.set_box_aspect(tuple(span))


def _draw_3d(
    ax: Axes,
    trace: Trace,
    obstacles: Sequence[object] | None = None,
    gates: Sequence[object] | None = None,
    horizons: int = 8,
) -> None:
    """The quadrotor's 3-D path, reference, predicted horizons, markers and scenery on ``ax``."""
    solids, frames = _solids(obstacles), [_gate_frame(g) for g in _gates(gates)]
    x, ref = trace.x[:, :3], _ref_positions(trace, 3)
    flown = x if ref is None else np.vstack([x, ref])
    z_range = (float(np.nanmin(flown[:, 2])), float(np.nanmax(flown[:, 2])))
    extent = [flown, *frames]
    handles: list[Line2D | Patch] = []
    ang = np.linspace(0, 2 * np.pi, 25)
    for ob in solids:
        if isinstance(ob, _Sphere):
            el = np.linspace(0, np.pi, 13)
            c, r = ob.center, ob.radius
            sx = c[0] + r * np.outer(np.cos(ang), np.sin(el))
            sy = c[1] + r * np.outer(np.sin(ang), np.sin(el))
            sz = c[2] + r * np.outer(np.ones_like(ang), np.cos(el))
            extent.append(np.array([c - r, c + r]))
            edge = 0.3
        else:
            z0, z1 = ob.z or z_range
            sx = ob.center[0] + ob.radius * np.outer(np.cos(ang), [1.0, 1.0])
            sy = ob.center[1] + ob.radius * np.outer(np.sin(ang), [1.0, 1.0])
            sz = np.outer(np.ones_like(ang), [z0, z1])
            edge = 0.0  # a cylinder's rims are drawn instead of its many vertical edges
            lo = np.r_[ob.center - ob.radius, z0]
            extent.append(np.array([lo, np.r_[ob.center + ob.radius, z1]]))
            for z in (z0, z1):
                ax.plot(sx[:, 0], sy[:, 0], np.full(len(ang), z), color="0.4", lw=0.8)
        ax.plot_surface(sx, sy, sz, color=_OBST, alpha=0.35, linewidth=edge, edgecolor="0.45")
    if solids:
        handles.append(Patch(facecolor=_OBST, alpha=0.5, edgecolor="0.45", label="obstacle"))
    for k, f in enumerate(frames):
        ax.plot(f[:, 0], f[:, 1], f[:, 2], color=_GATE, lw=2.5, label="gate" if k == 0 else None)
    steps = _plan_steps(trace, horizons)
    for k, i in enumerate(steps):
        plan = trace.plans[i, :, :3]
        ax.plot(
            plan[:, 0],
            plan[:, 1],
            plan[:, 2],
            color=_PLAN,
            lw=0.9,
            alpha=0.85,
            label="predicted horizons" if k == 0 else None,
        )
    if steps.size:
        extent.append(trace.plans[steps, :, :3].reshape(-1, 3))
    # the path wide and translucent, the reference dashed on top of it: a path that tracks
    # well would otherwise hide the reference (3-D axes draw in call order with
    # computed_zorder off, not by depth)
    ax.computed_zorder = False
    ax.plot(x[:, 0], x[:, 1], x[:, 2], color=_PATH, lw=3.0, alpha=0.5, label="path")
    if ref is not None:
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color=_REF, ls="--", lw=1.1, label="reference")
    floor = np.vstack(extent)[:, 2].min()
    ax.plot(x[:, 0], x[:, 1], np.full(len(x), floor), color=_PATH, lw=0.8, alpha=0.25)
    failed, _ = failure_masks(trace)
    if failed.any():
        xf = x[:-1][failed]
        ax.plot(
            xf[:, 0], xf[:, 1], xf[:, 2], "x", color="tab:red", ms=7, mew=1.6, label="failed step"
        )
    ax.plot(*x[0], "o", color="tab:green", ms=8, mec="k", label="start")
    ax.plot(*x[-1], "s", color="tab:red", ms=7, mec="k", label="end")
    _equalish(ax, np.vstack(extent))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # a short side keeps its labels apart
        axis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(elev=25, azim=-60)
    lines, _ = ax.get_legend_handles_labels()
    ax.legend(handles=[*handles, *lines], loc="upper left", fontsize=8, framealpha=0.85)


def _draw_error(ax: Axes, trace: Trace, d: int, window: float) -> None:
    """Position tracking error norm over time with its RMSE over t >= window (the trace's
    'tracking_rmse', as the run's summary), the estimation error if the trace has estimates,
    or the speed if there is no reference path."""
    ref = _ref_positions(trace, d)
    if ref is None:
        speed = trace.x[:, 3] if d == 2 else np.linalg.norm(trace.x[:, 3:6], axis=1)
        ax.plot(trace.t, speed, color="C0", lw=1.4, label="speed (no reference path)")
        ax.set_ylabel("speed [m/s]")
    else:
        comps = list(range(d))
        start = trace.t[trace.window(window)][0]
        e = np.linalg.norm(trace.x[:, :d] - ref, axis=1)
        rmse = trace.tracking_rmse(comps, window)
        ax.plot(
            trace.t,
            e,
            color="C3",
            lw=1.4,
            label=f"‖p − p_ref‖  (RMSE {rmse:.3g} m over t ≥ {start:g} s, max {e.max():.3g} m)",
        )
        if trace.x_hat is not None:
            est = np.linalg.norm(trace.x_hat[:, :d] - trace.x[:, :d], axis=1)
            ax.plot(
                trace.t,
                est,
                color="C2",
                lw=1.0,
                label=f"estimate ‖p̂ − p‖  (RMSE {trace.estimation_rmse(comps, window):.3g} m)",
            )
        if start > trace.t[0]:
            ax.axvspan(trace.t[0], start, color="0.9", lw=0, label="outside the RMSE window")
        ax.set_ylabel("position error [m]")
        ax.set_ylim(bottom=0.0)
    if trace.failure:
        ax.axvline(trace.t[-1], color="k", lw=1.2, ls=":", label=trace.failure)
    ax.legend(loc="best", fontsize=7)


def plot_car_topdown(
    trace: Trace,
    path: str | Path | None = None,
    track: Sequence[np.ndarray] | None = None,
    obstacles: Sequence[Sequence[float]] | None = None,
    title: str | None = None,
    horizons: int = 8,
) -> Figure:
    """Top view of a car trace: path, reference, ``horizons`` predicted horizons, start/end,
    optional ``track`` boundaries and disc ``obstacles`` (cx, cy, r); equal axes."""
    trace = _prepared(trace, "car", "plot_car_topdown")
    fig = Figure(figsize=(8, 7), layout="constrained")
    ax = fig.add_subplot()
    _draw_topdown(ax, trace, track, obstacles, horizons)
    ax.set_title(title or f"car path, top view ({trace.steps} steps)")
    return save(fig, path)


def plot_drone_3d(
    trace: Trace,
    path: str | Path | None = None,
    obstacles: Sequence[object] | None = None,
    gates: Sequence[object] | None = None,
    title: str | None = None,
    horizons: int = 8,
) -> Figure:
    """3-D view of a quadrotor trace: path, reference, ``horizons`` predicted horizons,
    start/end, optional ``obstacles`` and ``gates`` (formats in the module docstring)."""
    trace = _prepared(trace, "drone", "plot_drone_3d")
    fig = Figure(figsize=(8, 7), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    _draw_3d(ax, trace, obstacles, gates, horizons)
    ax.set_title(title or f"quadrotor path ({trace.steps} steps)")
    return save(fig, path)


def summary_figure(
    trace: Trace,
    kind: str,
    path: str | Path | None,
    title: str | None = None,
    window: float = 0.0,
    **kw: object,
) -> Figure:
    """One page: the top view (``kind="car"``) or 3-D view (``"drone"``) on the left; the
    position error norm (its RMSE over t >= window), the controls against their limits and the
    solve times on the right; the path drawn is the true one where the trace has it.

    ``kw`` goes to the view: ``track``, ``obstacles``, ``horizons`` for the car and
    ``obstacles``, ``gates``, ``horizons`` for the drone. Saved to ``path`` if given.
    """
    trace = _prepared(trace, kind, "summary_figure")
    d = KINDS[kind][3]
    controls = component_groups(trace.control_names, trace.u.shape[1] > 2, 4)
    rows = len(controls) + 2
    footprints = _footprints(kw.get("obstacles")) if d == 3 else []
    flatness = _flatness(trace, kw) if d == 2 else 1.0
    if flatness < 0.3:  # a long strip (a road): the view across the top, fitted to it
        view_h = float(np.clip(14.0 * flatness, 1.2, 3.5))
        fig = Figure(figsize=(15, view_h + 6.0), layout="constrained")
        outer = fig.add_gridspec(2, 1, height_ratios=[view_h + 0.8, 6.0])
        view = fig.add_subplot(outer[0])
        _draw_topdown(view, trace, legend_below=True, **kw)
        half = -(-rows // 2)
        cells = outer[1].subgridspec(half, 2)
        places = [cells[i % half, i // half] for i in range(rows)]
    else:
        fig = Figure(figsize=(15, 7.5), layout="constrained")
        # an empty middle column keeps the 3-D view's z label off the time series
        grid = fig.add_gridspec(rows, 3, width_ratios=[1.1, 0.08, 1])
        if footprints:  # the 3-D view above a top view at equal scales, with the obstacles
            left = grid[:, 0].subgridspec(2, 1, height_ratios=[1.3, 1])
            view = fig.add_subplot(left[0], projection="3d")
            top = fig.add_subplot(left[1])
            _draw_topdown(top, trace, obstacles=footprints, horizons=kw.get("horizons", 8))
            top.set_title("top view (equal scales)", fontsize=10)
        else:
            view = fig.add_subplot(grid[:, 0], projection="3d" if d == 3 else None)
        places = [grid[i, 2] for i in range(rows)]
        if d == 3:
            _draw_3d(view, trace, **kw)
        else:
            _draw_topdown(view, trace, **kw)
    view.set_title("3-D view" if d == 3 else "top view")
    first = fig.add_subplot(places[0])
    series = [first, *(fig.add_subplot(place, sharex=first) for place in places[1:])]
    _draw_error(first, trace, d, window)
    for ax, idx in zip(series[1:-1], controls, strict=True):
        draw_controls(ax, trace, idx)
    draw_solve_time(series[-1], trace)
    bottom = {id(ax) for ax in series if ax.get_subplotspec().is_last_row()}
    for ax in series:
        ax.grid(True, alpha=0.3)
        ax.set_xlim(trace.t[0], trace.t[-1])
        if id(ax) in bottom:
            ax.set_xlabel("t [s]")
        else:
            ax.tick_params(labelbottom=False)
    title = title or f"{kind}: {default_title(trace)}"
    fig.suptitle(title + (f"\n{trace.failure}" if trace.failure else ""), fontsize=11)
    return save(fig, path)


def _footprints(obstacles: Sequence[object] | None) -> list[tuple[float, float, float]]:
    """The drone obstacles seen from above: discs (cx, cy, r)."""
    return [(*ob.center[:2], ob.radius) for ob in _solids(obstacles)]


def _flatness(trace: Trace, kw: dict) -> float:
    """The short side over the long side of what the top view shows (path, reference,
    track, obstacles)."""
    pts = [trace.x[:, :2]]
    ref = _ref_positions(trace, 2)
    pts += [] if ref is None else [ref]
    pts += [np.asarray(line, dtype=float).reshape(-1, 2) for line in kw.get("track") or ()]
    pts += [np.array([c - r, c + r]) for c, r in _discs(kw.get("obstacles"))]
    xy = np.vstack(pts)
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    span = xy.max(axis=0) - xy.min(axis=0)
    return float(span.min() / max(span.max(), 1e-9))
