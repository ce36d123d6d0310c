"""Time-series plots of a closed-loop ``Trace``: states, controls, constraint margins, solve times.

Figures are built with ``matplotlib.figure.Figure`` directly, never through ``pyplot``, so no
window is opened and nothing is kept in pyplot's figure registry; ``savefig`` renders with Agg.

Units come from the component names (see 'nmpc.ocp.labels'): a label such as "px [m]" carries
its unit, the bare names of the shipped models are looked up in 'nmpc.ocp.labels.UNITS'.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from nmpc.ocp.labels import component_groups, group_label, split_unit

from .trace import Trace

DPI = 100


def component_names(names: Sequence[str], n: int, prefix: str) -> list[str]:
    """``names`` if there are ``n`` of them, ``prefix0 ... prefix{n-1}`` if there are none."""
    if not names:
        return [f"{prefix}{i}" for i in range(n)]
    if len(names) != n:
        raise ValueError(f"{len(names)} names given for {n} components: {list(names)}")
    return list(names)


def check_trace(trace: Trace) -> None:
    """Raise ``ValueError`` unless the trace's arrays have consistent shapes and K >= 1 steps."""
    t, x, u = np.asarray(trace.t), np.asarray(trace.x), np.asarray(trace.u)
    if x.ndim != 2 or u.ndim != 2 or t.ndim != 1:
        raise ValueError(
            f"trace t, x, u must be 1-D, 2-D, 2-D; got shapes {t.shape}, {x.shape}, {u.shape}"
        )
    K = len(u)
    if K < 1:
        raise ValueError("the trace has no steps to plot")
    if len(t) != K + 1 or len(x) != K + 1:
        raise ValueError(
            f"a trace of {K} steps needs {K + 1} times and states, got {len(t)} and {len(x)}"
        )
    if trace.ref is not None:
        ref = np.asarray(trace.ref)
        if ref.ndim != 2 or len(ref) != K + 1 or ref.shape[1] > x.shape[1]:
            raise ValueError(
                f"trace.ref must be (K+1, nr) with nr <= nx = {x.shape[1]} (its columns are the "
                f"leading state components), got {ref.shape}"
            )
    if trace.plans is not None:
        plans = np.asarray(trace.plans)
        if plans.ndim != 3 or len(plans) != K or plans.shape[2] != x.shape[1]:
            raise ValueError(f"trace.plans must be (K, N+1, {x.shape[1]}), got {plans.shape}")
    for what in ("solve_time", "step_time", "success", "fallback"):
        n = len(getattr(trace, what))
        if n not in (0, K):
            raise ValueError(f"trace.{what} has {n} entries for {K} steps")
    component_names(trace.state_names, x.shape[1], "x")
    component_names(trace.control_names, u.shape[1], "u")


def failure_masks(trace: Trace) -> tuple[np.ndarray, np.ndarray]:
    """Per step: whether the solve failed (neither converged nor capped) and whether a
    fallback was applied (empty = none)."""
    K = len(trace.u)
    success = np.asarray(trace.success, dtype=bool)
    fallback = np.asarray(trace.fallback, dtype=bool)
    capped = np.asarray(trace.capped, dtype=bool)
    failed = ~success & ~capped if capped.size == success.size else ~success
    failed = failed if success.size else np.zeros(K, dtype=bool)
    return failed, fallback if fallback.size else np.zeros(K, dtype=bool)


def draw_states(ax: Axes, trace: Trace, idx: Sequence[int]) -> None:
    """States ``idx`` against time, their references dashed in the same colour where given."""
    names = component_names(trace.state_names, trace.x.shape[1], "x")
    nr = 0 if trace.ref is None else trace.ref.shape[1]
    for k, i in enumerate(idx):
        color = f"C{k}"
        ax.plot(trace.t, trace.x[:, i], color=color, lw=1.4, label=split_unit(names[i])[0])
        if i < nr:
            ax.plot(trace.t, trace.ref[:, i], color=color, lw=1.0, ls="--", alpha=0.8)
    if nr and any(i < nr for i in idx):
        ax.plot([], [], color="0.4", ls="--", lw=1.0, label="reference")
    ax.set_ylabel(group_label([names[i] for i in idx]))
    if len(idx) > 1 or (nr and idx[0] < nr):
        ax.legend(loc="best", fontsize=7, ncols=min(4, len(idx) + 1))


def draw_controls(ax: Axes, trace: Trace, idx: Sequence[int]) -> None:
    """Controls ``idx`` as held steps over each interval, with finite limits dashed."""
    names = component_names(trace.control_names, trace.u.shape[1], "u")
    for k, i in enumerate(idx):
        ax.stairs(
            trace.u[:, i],
            trace.t,
            color=f"C{k}",
            lw=1.4,
            baseline=None,
            label=split_unit(names[i])[0],
        )
    label = "limit"
    for bounds in (trace.u_lb, trace.u_ub):
        if bounds is None:
            continue
        values = np.asarray(bounds, dtype=float)[list(idx)]
        shared = np.allclose(values, values[0], equal_nan=True)
        for k, b in enumerate(values[:1] if shared else values):
            if np.isfinite(b):
                ax.axhline(b, color="0.3" if shared else f"C{k}", ls="--", lw=0.9, label=label)
                label = None
    ax.set_ylabel(group_label([names[i] for i in idx]))
    ax.legend(loc="best", fontsize=7, ncols=min(5, len(idx) + 1))


def draw_margins(ax: Axes, trace: Trace) -> None:
    """Constraint margins (thin), their minimum (bold), the zero line and violations in red."""
    m = np.asarray(trace.margins, dtype=float)
    m = np.where(np.isfinite(m), m, np.nan)[:, ~np.all(~np.isfinite(m), axis=0)]
    t = trace.t
    for j in range(m.shape[1]):
        ax.plot(t, m[:, j], lw=0.7, alpha=0.45, color=f"C{j % 10}")
    worst = np.nanmin(m, axis=1)
    ax.plot(t, worst, color="k", lw=1.4, label=f"minimum of {m.shape[1]} margins")
    ax.axhline(0.0, color="0.2", lw=0.8)
    violated = worst < 0
    if violated.any():
        ax.fill_between(
            t, worst, 0.0, where=violated, color="tab:red", alpha=0.3, lw=0, interpolate=True
        )
        ax.plot(
            t[violated],
            worst[violated],
            "o",
            color="tab:red",
            ms=3,
            label=f"violated (max {-np.nanmin(worst):.2g})",
        )
    ax.set_ylabel("constraint margin")
    ax.legend(loc="best", fontsize=7)


def draw_solve_time(ax: Axes, trace: Trace, log: bool | None = None) -> None:
    """Solve (and whole-step) time per step in ms, failed and fallback steps marked.

    ``log``: logarithmic time axis; by default when the times span more than a factor 30.
    """
    K = len(trace.u)
    st = 1e3 * np.asarray(trace.solve_time, dtype=float)
    t = trace.t[:K]
    ax.set_ylabel("time per step [ms]")
    if st.size == 0:
        ax.text(
            0.5,
            0.5,
            "no solver statistics",
            transform=ax.transAxes,
            ha="center",
            va="center",
            color="0.4",
        )
        return
    if len(trace.step_time):
        ax.plot(t, 1e3 * np.asarray(trace.step_time), color="0.6", lw=0.8, label="step (total)")
    ax.plot(t, st, color="C0", lw=1.0, marker=".", ms=2.5, label="solve")
    ax.axhline(np.median(st), color="C0", ls=":", lw=0.9, label=f"median {np.median(st):.3g} ms")
    if trace.period is not None:
        ax.axhline(1e3 * trace.period, color="tab:red", ls="--", lw=0.8, label="period")
    capped = trace._flags("capped")
    if capped.any():
        ax.plot(
            t[capped], st[capped], "+", color="tab:purple", ms=6, label=f"capped ({capped.sum()})"
        )
    failed, fallback = failure_masks(trace)
    if failed.any():
        ax.plot(
            t[failed],
            st[failed],
            "x",
            color="tab:red",
            ms=6,
            mew=1.5,
            label=f"failed ({failed.sum()})",
        )
    if fallback.any():
        ax.plot(
            t[fallback],
            st[fallback],
            "v",
            color="tab:orange",
            ms=5,
            mfc="none",
            label=f"fallback ({fallback.sum()})",
        )
    positive = st[st > 0]
    if log is None:
        log = positive.size > 0 and positive.max() > 30 * positive.min()
    if log:
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.legend(loc="best", fontsize=7, ncols=2)


def default_title(trace: Trace) -> str:
    """One line of headline numbers: steps, solve time, failures, violation, tracking RMSE."""
    s = trace.summary()
    parts = [f"{s['steps']} steps"]
    if len(trace.solve_time):
        parts.append(
            f"solve median {1e3 * s['solve_time_median']:.3g} ms, "
            f"max {1e3 * s['solve_time_max']:.3g} ms"
        )
    failed, fallback = failure_masks(trace)
    parts.append(f"{failed.sum()} failed, {fallback.sum()} fallback")
    if trace.margins is not None and trace.margins.size:
        parts.append(f"max violation {s['max_violation']:.2g}")
    if trace.ref is not None:
        nr = trace.ref.shape[1]
        parts.append(f"tracking RMSE {trace.tracking_rmse(slice(0, nr)):.3g}")
    return " | ".join(parts)


def save(fig: Figure, path: str | Path | None) -> Figure:
    """Write ``fig`` to ``path`` (format by extension) at ``DPI`` if a path is given."""
    if path is not None:
        fig.savefig(path, dpi=DPI)
    return fig


def plot_trace(trace: Trace, path: str | Path | None = None, title: str | None = None) -> Figure:
    """States (left column) next to controls, constraint margins and solve times (right column).

    One panel per state, or for nx > 6 one per run of up to three states sharing a unit
    (positions, velocities, angles, rates for the quadrotor); references dashed. Controls are
    steps against their limits, grouped in one panel when nu > 2 and they share a unit. The
    margin panel appears only if the trace has margins. Saved to ``path`` if given.
    """
    check_trace(trace)
    nx, nu = trace.x.shape[1], trace.u.shape[1]
    states = component_groups(component_names(trace.state_names, nx, "x"), nx > 6, 3)
    controls = component_groups(component_names(trace.control_names, nu, "u"), nu > 2, 4)
    margins = trace.margins is not None and np.isfinite(np.asarray(trace.margins)).any()
    n_right = len(controls) + int(margins) + 1
    rows = max(len(states), n_right)
    fig = Figure(figsize=(13, 1.0 + 1.9 * rows), layout="constrained")
    left, right = fig.subfigures(1, 2, width_ratios=[1, 1])
    ax_states = np.atleast_1d(left.subplots(len(states), 1, sharex=True))
    ax_right = np.atleast_1d(right.subplots(n_right, 1, sharex=True))
    for ax, idx in zip(ax_states, states, strict=True):
        draw_states(ax, trace, idx)
    for ax, idx in zip(ax_right, controls, strict=False):
        draw_controls(ax, trace, idx)
    if margins:
        draw_margins(ax_right[len(controls)], trace)
    draw_solve_time(ax_right[-1], trace)
    for ax in (*ax_states, *ax_right):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(trace.t[0], trace.t[-1])
    ax_states[-1].set_xlabel("t [s]")
    ax_right[-1].set_xlabel("t [s]")
    fig.suptitle(title or default_title(trace), fontsize=11)
    return save(fig, path)
