"""What a results document looks like: rich tables, matplotlib plots, a markdown report.

The best cell of an open-loop problem is the fastest (median solve time) successful cell whose
accuracy error, max(final-state error, between-grid path violation) of the re-simulation, is
at most ``tol`` and whose objective is within 1 % of the median objective at the same N; of a
closed-loop scenario, the one with the smallest 95th-percentile step time among the runs
without failed steps whose tracking RMSE is within 10 % of the best RMSE.
The baseline is a reference column and never the best. The Pareto front of a problem is the
set of successful cells that no other cell beats in both solve time and accuracy.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from nmpc.transcription.outputs import write_atomic, write_text_atomic

from .cells import BASELINE, is_baseline, label

DEFAULT_TOL = 1e-2
_FLOOR = 1e-12  # accuracy errors below this are plotted at it


# -- selection -----------------------------------------------------------------------------
def groups(doc: dict, mode: str) -> dict[str, list[dict]]:
    """The cells of ``mode`` by problem, in matrix order."""
    out: dict[str, list[dict]] = {}
    for c in doc["cells"]:
        if c["spec"]["mode"] == mode:
            out.setdefault(c["spec"]["problem"], []).append(c)
    return out


def accuracy(cell: dict) -> float | None:
    """max(final_error, path_violation) of an open-loop cell (None if not re-simulated)."""
    m = cell["metrics"]
    if m.get("final_error") is None:
        return None
    return max(m["final_error"], m.get("path_violation") or 0.0)


def _solved(cell: dict) -> bool:
    return cell["ok"] and bool(cell["metrics"].get("success")) and accuracy(cell) is not None


def objective_gap(cell: dict, cells: list[dict]) -> float:
    """|J - J_med| / |J_med|, J_med the median objective of the successful cells at the same
    N: a larger gap means a materially different discrete problem (a coarser or different
    control parameterisation), whatever its accuracy."""
    same = [
        c["metrics"]["objective"]
        for c in cells
        if _solved(c) and c["metrics"]["N"] == cell["metrics"]["N"]
    ]
    J_med = float(np.median(same))
    return abs(cell["metrics"]["objective"] - J_med) / max(abs(J_med), 1e-12)


def best_open_loop(cells: list[dict], tol: float = DEFAULT_TOL) -> dict | None:
    """The fastest successful non-baseline cell with accuracy error <= tol and an objective
    within 1 % of the median at its N (else the most accurate successful one)."""
    ok = [c for c in cells if _solved(c) and not is_baseline(c["spec"]["method"])]
    good = [c for c in ok if accuracy(c) <= tol and objective_gap(c, cells) <= 0.01]
    if good:
        return min(good, key=lambda c: c["timing"]["solve_time_median"])
    return min(ok, key=accuracy) if ok else None


def best_closed_loop(cells: list[dict]) -> dict | None:
    """Smallest p95 step time among failure-free runs within 10 % of the best RMSE."""
    ok = [
        c
        for c in cells
        if c["ok"]
        and not is_baseline(c["spec"]["method"])
        and c["metrics"]["failed_steps"] == 0
        and c["metrics"].get("tracking_rmse") is not None
    ]
    if not ok:
        return None
    rmse = min(c["metrics"]["tracking_rmse"] for c in ok)
    close = [c for c in ok if c["metrics"]["tracking_rmse"] <= 1.1 * rmse + 1e-12]
    return min(close, key=lambda c: c["timing"]["step_time_p95"])


def pareto_front(cells: list[dict]) -> list[dict]:
    """Successful cells not dominated in (median solve time, accuracy error), by time."""
    pts = [c for c in cells if _solved(c)]

    def dominated(c: dict) -> bool:
        t, a = c["timing"]["solve_time_median"], accuracy(c)
        return any(
            o["timing"]["solve_time_median"] <= t
            and accuracy(o) <= a
            and (o["timing"]["solve_time_median"] < t or accuracy(o) < a)
            for o in pts
        )

    return sorted(
        [c for c in pts if not dominated(c)], key=lambda c: c["timing"]["solve_time_median"]
    )


def best_ids(doc: dict, tol: float = DEFAULT_TOL) -> set[str]:
    """Ids of the best cell of every problem and scenario."""
    best = [best_open_loop(cs, tol) for cs in groups(doc, "open_loop").values()]
    best += [best_closed_loop(cs) for cs in groups(doc, "closed_loop").values()]
    return {c["id"] for c in best if c is not None}


# -- tables --------------------------------------------------------------------------------
def _g(v, fmt: str = ".3g") -> str:
    return "-" if v is None else format(v, fmt)


def _ms(v) -> str:
    return "-" if v is None else f"{1e3 * v:.3g}"


# (key, header) of every column; the terminal shows COMPACT_* by default (it fits in 100
# columns), '--wide' all of them, '--columns' a selection by key; the markdown has all.
OPEN_TABLE = [
    ("best", ""),
    ("problem", "problem"),
    ("method", "method"),
    ("N", "N"),
    ("ok", "ok"),
    ("iter", "iter"),
    ("objective", "objective"),
    ("viol", "viol"),
    ("final_err", "final err"),
    ("path_viol", "path viol"),
    ("accuracy", "accuracy"),
    ("solve_ms", "solve ms ± iqr"),
    ("build_s", "build s"),
    ("x_base", "x base"),
    ("size", "vars/cons"),
    ("nnz", "nnz J/H"),
]
LOOP_TABLE = [
    ("best", ""),
    ("scenario", "scenario"),
    ("method", "method"),
    ("N", "N"),
    ("rmse", "RMSE m"),
    ("cost", "J_cl"),
    ("fail", "fail/fb"),
    ("viol", "viol"),
    ("step_ms", "step ms med/p95/max"),
    ("solve_ms", "solve ms"),
    ("overhead_ms", "overhead ms"),
    ("iter", "iter med/max"),
    ("misses", "misses"),
    ("x_base", "x base"),
]
OPEN_COLUMNS = [header for _, header in OPEN_TABLE]
LOOP_COLUMNS = [header for _, header in LOOP_TABLE]
COMPACT_OPEN = ("best", "method", "N", "ok", "iter", "objective", "accuracy", "solve_ms", "x_base")
COMPACT_LOOP = ("best", "method", "N", "rmse", "fail", "step_ms", "iter", "misses", "x_base")
#: shorter (header, cell) of a few columns in the compact table
_SHORT = {
    "solve_ms": ("solve ms", lambda v: v.split(" ± ")[0]),
    "fail": ("fail", lambda v: v.split("/")[0]),
    "step_ms": ("step ms", lambda v: "/".join(v.split("/")[:2])),
    "iter": ("iter", lambda v: v),
    "misses": ("misses", lambda v: v.split(" @ ")[0]),
}


def table_columns(columns: str | list[str] | None) -> tuple[list[str], list[str]]:
    """The keys of the open- and closed-loop columns to print: None the compact default,
    'wide' all of them, else a selection (keys of OPEN_TABLE or LOOP_TABLE, in their order)."""
    open_keys, loop_keys = [k for k, _ in OPEN_TABLE], [k for k, _ in LOOP_TABLE]
    if columns is None:
        return list(COMPACT_OPEN), list(COMPACT_LOOP)
    if columns == "wide":
        return open_keys, loop_keys
    if isinstance(columns, str) or not all(isinstance(c, str) for c in columns):
        raise TypeError(f"columns must be None, 'wide' or a list of column keys, got {columns!r}")
    unknown = [c for c in columns if c not in open_keys and c not in loop_keys]
    if unknown or not columns:
        known = list(dict.fromkeys(open_keys + loop_keys))
        raise ValueError(f"unknown columns {unknown}; columns: {', '.join(known)}")
    return [k for k in open_keys if k in columns], [k for k in loop_keys if k in columns]


def open_rows(doc: dict, tol: float = DEFAULT_TOL) -> list[list[str]]:
    """The open-loop table, best cells starred."""
    best = best_ids(doc, tol)
    rows = []
    for problem, cells in groups(doc, "open_loop").items():
        for c in cells:
            m, t, s = c["metrics"], c["timing"], c["spec"]
            if not c["ok"]:
                rows.append(
                    ["", problem, label(s), str(s["N"] or "-"), "ERROR"]
                    + [""] * (len(OPEN_COLUMNS) - 5)
                )
                continue
            rows.append(
                [
                    "*" if c["id"] in best else "",
                    problem,
                    label(s),
                    str(m["N"]),
                    "yes" if m["success"] else "NO",
                    str(m["iterations"]),
                    _g(m["objective"], ".6g"),
                    _g(m["constraint_violation"], ".1e"),
                    _g(m["final_error"], ".1e"),
                    _g(m["path_violation"], ".1e"),
                    _g(accuracy(c), ".1e"),
                    f"{_ms(t['solve_time_median'])} ± {_ms(t['solve_time_iqr'])}",
                    _g(t["build_time"], ".2f"),
                    _g(t.get("vs_baseline"), ".2f"),
                    f"{m['variables']}/{m['constraints']}",
                    f"{m['nnz_jacobian']}/{m['nnz_hessian']}",
                ]
            )
    return rows


def loop_rows(doc: dict) -> list[list[str]]:
    """The closed-loop table, best cells starred."""
    best = best_ids(doc)
    rows = []
    for scenario, cells in groups(doc, "closed_loop").items():
        for c in cells:
            m, t, s = c["metrics"], c["timing"], c["spec"]
            if not c["ok"]:
                rows.append(
                    ["", scenario, label(s), str(s["N"] or "-"), "ERROR"]
                    + [""] * (len(LOOP_COLUMNS) - 5)
                )
                continue
            rows.append(
                [
                    "*" if c["id"] in best else "",
                    scenario,
                    label(s),
                    str(m["N"]),
                    _g(m["tracking_rmse"], ".3g"),
                    _g(m["closed_loop_cost"], ".6g"),
                    f"{m['failed_steps']}/{m['fallback_steps']}",
                    _g(m["max_violation"], ".1e"),
                    f"{_ms(t['step_time_median'])}/{_ms(t['step_time_p95'])}/"
                    f"{_ms(t['step_time_max'])}",
                    _ms(t["solve_time_median"]),
                    _ms(t["overhead_median"]),
                    f"{m['iterations_median']:g}/{m['iterations_max']}",
                    f"{t['deadline_misses']}/{m['steps']} @ {_ms(t['period'])} ms",
                    _g(t.get("vs_baseline"), ".2f"),
                ]
            )
    return rows


def print_tables(
    doc: dict, tol: float = DEFAULT_TOL, console=None, columns: str | list[str] | None = None
) -> None:
    """The open- and closed-loop tables in the terminal (rich): the compact columns by
    default (each problem a heading row), all with columns='wide', or the keys given (see
    'table_columns')."""
    from rich import box
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = console or Console()
    open_keys, loop_keys = table_columns(columns)
    compact = columns is None
    for title, table_spec, keys, rows in (
        (
            f"open loop (* best: fastest with accuracy error <= {tol:g} and objective within 1 %)",
            OPEN_TABLE,
            open_keys,
            open_rows(doc, tol),
        ),
        (
            "closed loop (* best: smallest p95 step time within 10 % of the best RMSE)"
            + (
                "\nstep ms: median/p95, iter: median/max, misses: of the control period"
                if compact
                else ""
            ),
            LOOP_TABLE,
            loop_keys,
            loop_rows(doc),
        ),
    ):
        if not rows or not keys:
            continue
        index = {k: i for i, (k, _) in enumerate(table_spec)}
        headers = dict(table_spec)
        group_key = table_spec[1][0]
        table = Table(
            title=title,
            title_justify="left",
            header_style="bold",
            box=box.SIMPLE_HEAD,
            pad_edge=False,
            collapse_padding=True,
        )
        for k in keys:
            header = _SHORT[k][0] if compact and k in _SHORT else headers[k]
            table.add_column(
                header,
                justify="left" if k in ("problem", "scenario", "method") else "right",
                no_wrap=k != "method",  # a long method spec wraps rather than being cut
            )
        previous = None
        for row in rows:
            if row[1] != previous:
                if previous is not None:
                    table.add_section()
                if group_key not in keys:  # the problem as a heading row
                    heading = ["" for _ in keys]
                    heading[keys.index("method") if "method" in keys else 0] = row[1]
                    table.add_row(*map(escape, heading), style="bold")
            previous = row[1]
            cells = [row[index[k]] for k in keys]
            if compact:
                cells = [
                    _SHORT[k][1](v) if k in _SHORT else v for k, v in zip(keys, cells, strict=True)
                ]
            table.add_row(*map(escape, cells), style="bold green" if row[0] == "*" else None)
        console.print(table)


def markdown_table(columns: list[str], rows: list[list[str]]) -> str:
    esc = [[v.replace("|", "\\|") for v in r] for r in rows]
    lines = [
        "| " + " | ".join(c or "best" for c in columns) + " |",
        "|" + "|".join("---" for _ in columns) + "|",
    ]
    lines += ["| " + " | ".join(r) + " |" for r in esc]
    return "\n".join(lines)


# -- plots ---------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def method_colors(doc: dict) -> dict[str, tuple]:
    """A fixed colour per method (baseline black), in matrix order."""
    plt = _pyplot()
    methods = list(dict.fromkeys(label(c["spec"]) for c in doc["cells"]))
    methods = [m for m in methods if m != BASELINE]
    cmap = plt.get_cmap("tab10")
    colors = {m: cmap(i % 10) for i, m in enumerate(methods)}
    colors[BASELINE] = (0.0, 0.0, 0.0, 1.0)
    return colors


_SUBS = ((1.0,), (1.0, 2.0, 5.0), (1.0, 2.0, 3.0, 5.0, 7.0), tuple(np.arange(1.0, 10.0)))


def log_subs(lo: float, hi: float, least: int = 4) -> tuple[float, ...] | None:
    """The sparsest of 1, (1, 2, 5), (1, 2, 3, 5, 7), 1..9 times 10^k that puts at least
    'least' ticks in [lo, hi]; None when even all nine do not (a range of a fraction of a
    decade, which then gets evenly spaced plain ticks)."""
    lo, hi = max(min(lo, hi), 1e-300), max(lo, hi)
    decades = np.arange(np.floor(np.log10(lo)) - 1, np.ceil(np.log10(hi)) + 1)
    for subs in _SUBS:
        ticks = np.outer(10.0**decades, subs).ravel()
        if np.count_nonzero((ticks >= lo * (1 - 1e-9)) & (ticks <= hi * (1 + 1e-9))) >= least:
            return subs
    return None


def _style(ax, title: str, xlabel: str, ylabel: str, logx: bool = True, logy: bool = True) -> None:
    """Log axes with at least four labelled ticks (1, 2, 5 x 10^k or denser as the range
    needs, in plain numbers), small fonts, a light grid; call it once the limits are set."""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    plain = FuncFormatter(lambda v, _: f"{v:.4g}")  # 2000 rather than 2e+03
    for axis, log, lim in ((ax.xaxis, logx, ax.get_xlim()), (ax.yaxis, logy, ax.get_ylim())):
        if log:
            subs = log_subs(*lim)
            many = np.log10(max(lim) / max(min(lim), 1e-300)) > 8  # every other decade
            if subs is None:  # a fraction of a decade: plain steps of 1, 2, 2.5 or 5 x 10^k
                axis.set_major_locator(
                    MaxNLocator(nbins=6, steps=[1, 2, 2.5, 5, 10], min_n_ticks=4)
                )
            else:
                axis.set_major_locator(LogLocator(base=10, subs=subs, numticks=6 if many else 40))
            axis.set_minor_locator(LogLocator(base=10, subs=np.arange(2.0, 10.0), numticks=40))
            axis.set_minor_formatter(NullFormatter())
        axis.set_major_formatter(plain)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="major", alpha=0.3)


def draw_pareto(ax, cells: list[dict], colors: dict, title: str, best: set[str]) -> None:
    """Solve time vs accuracy error, N as marker size, the Pareto front as a line."""
    sizes = sorted({c["metrics"]["N"] for c in cells if c["ok"]})
    for c in cells:
        if not _solved(c):
            continue
        i = sizes.index(c["metrics"]["N"])
        x, y = 1e3 * c["timing"]["solve_time_median"], max(accuracy(c), _FLOOR)
        base = c["spec"]["method"] == BASELINE
        ax.scatter(
            x,
            y,
            s=18 + 22 * i,
            color=colors[label(c["spec"])],
            marker="x" if base else "o",
            alpha=0.85,
            zorder=3,
        )
        if c["id"] in best:
            ax.scatter(x, y, s=140 + 22 * i, facecolors="none", edgecolors="k", lw=1.2, zorder=4)
    front = pareto_front(cells)
    if front:
        ax.step(
            [1e3 * c["timing"]["solve_time_median"] for c in front],
            [max(accuracy(c), _FLOOR) for c in front],
            where="post",
            color="0.5",
            lw=0.8,
            ls="--",
            zorder=2,
        )
    _style(ax, title, "median solve time [ms]", "accuracy error (re-simulation)")


def draw_vs_N(ax, cells: list[dict], colors: dict, title: str, what: str) -> None:
    """``what`` ('time' or 'iterations') against N, one line per method."""
    by_method: dict[str, list[tuple[int, float]]] = {}
    for c in cells:
        if not c["ok"]:
            continue
        y = 1e3 * c["timing"]["solve_time_median"] if what == "time" else c["metrics"]["iterations"]
        by_method.setdefault(label(c["spec"]), []).append((c["metrics"]["N"], y))
    for method, pts in by_method.items():
        pts.sort()
        ax.plot(
            *zip(*pts, strict=True),
            marker="x" if method == BASELINE else "o",
            ms=4,
            lw=1.2,
            color=colors[method],
            ls=":" if method == BASELINE else "-",
        )
    _style(ax, title, "N", "median solve time [ms]" if what == "time" else "Ipopt iterations")


def draw_closed_loop(ax, cells: list[dict], colors: dict, title: str, best: set[str]) -> None:
    """Tracking RMSE vs per-step time: median with a bar to the 95th percentile."""
    for c in cells:
        if not c["ok"] or c["metrics"].get("tracking_rmse") is None:
            continue
        t, m = c["timing"], c["metrics"]
        x, hi, y = 1e3 * t["step_time_median"], 1e3 * t["step_time_p95"], m["tracking_rmse"]
        col = colors[label(c["spec"])]
        ax.errorbar(
            [x],
            [y],
            xerr=[[0.0], [hi - x]],
            fmt="x" if c["spec"]["method"] == BASELINE else "o",
            color=col,
            ms=5,
            capsize=2,
            lw=1,
        )
        if c["id"] in best:
            ax.scatter([x], [y], s=140, facecolors="none", edgecolors="k", lw=1.2, zorder=4)
        if m["failed_steps"]:
            ax.annotate(f"{m['failed_steps']} failed", (x, y), fontsize=6, color="r")
    rmse = [
        c["metrics"]["tracking_rmse"]
        for c in cells
        if c["ok"] and (c["metrics"].get("tracking_rmse") or 0.0) > 0.0
    ]
    if rmse:  # log: RMSEs of 0.5 mm and 0.5 m in one panel (a linear axis puts most on zero)
        ax.set_yscale("log")
        ax.set_ylim(min(rmse) / 1.6, max(rmse) * 1.6)
    _style(ax, f"closed loop: {title}", "step time [ms] (median, bar to p95)", "tracking RMSE [m]")


def _legend(fig, colors: dict, doc: dict) -> None:
    from matplotlib.lines import Line2D

    used = {label(c["spec"]) for c in doc["cells"]}
    handles = [
        Line2D(
            [],
            [],
            color=col,
            marker="x" if m == BASELINE else "o",
            ls="",
            label="baseline (plain CasADi)" if m == BASELINE else m,
        )
        for m, col in colors.items()
        if m in used
    ]
    handles.append(Line2D([], [], color="k", marker="o", mfc="none", ms=10, ls="", label="best"))
    fig.legend(
        handles=handles, loc="lower center", ncol=min(len(handles), 4), fontsize=8, frameon=False
    )


PANELS = ("pareto", "scaling", "closed_loop")


def plot(
    doc: dict, path: str | Path, panels: tuple[str, ...] = PANELS, tol: float = DEFAULT_TOL
) -> Path | None:
    """One figure with the requested panels (rows: Pareto per problem, time and iterations
    vs N per problem, closed-loop RMSE vs step time per scenario); None if nothing to show."""
    plt = _pyplot()
    colors, best = method_colors(doc), best_ids(doc, tol)
    opened, loops = groups(doc, "open_loop"), groups(doc, "closed_loop")
    rows: list[tuple[dict, Callable]] = []
    if "pareto" in panels and opened:
        rows.append((opened, lambda ax, k, cs: draw_pareto(ax, cs, colors, k, best)))
    if "scaling" in panels and any(
        len({c["metrics"].get("N") for c in cs}) > 1 for cs in opened.values()
    ):
        rows.append((opened, lambda ax, k, cs: draw_vs_N(ax, cs, colors, k, "time")))
        rows.append((opened, lambda ax, k, cs: draw_vs_N(ax, cs, colors, k, "iterations")))
    if "closed_loop" in panels and loops:
        rows.append((loops, lambda ax, k, cs: draw_closed_loop(ax, cs, colors, k, best)))
    if not rows:
        return None
    ncol = max(len(g) for g, _ in rows)
    height = 2.9 * len(rows) + 0.7
    fig, axes = plt.subplots(len(rows), ncol, figsize=(3.4 * ncol, height), squeeze=False)
    for r, (group, draw) in enumerate(rows):
        for i in range(ncol):
            ax = axes[r][i]
            if i < len(group):
                key = list(group)[i]
                draw(ax, key, group[key])
            else:
                ax.axis("off")
    _legend(fig, colors, doc)
    fig.tight_layout(rect=(0, 0.7 / height, 1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=110))
    plt.close(fig)
    return path


# -- markdown ------------------------------------------------------------------------------
def best_summary(doc: dict, tol: float = DEFAULT_TOL) -> list[str]:
    """One line per problem and scenario: its best cell and why."""
    lines = []
    for problem, cells in groups(doc, "open_loop").items():
        c = best_open_loop(cells, tol)
        if c is not None:
            lines.append(
                f"{problem}: `{c['spec']['method']}` N={c['metrics']['N']}, "
                f"{_ms(c['timing']['solve_time_median'])} ms, accuracy error "
                f"{accuracy(c):.1e}, {c['metrics']['iterations']} iterations"
            )
    for scenario, cells in groups(doc, "closed_loop").items():
        c = best_closed_loop(cells)
        if c is not None:
            t = c["timing"]
            lines.append(
                f"{scenario} (closed loop): `{c['spec']['method']}` N="
                f"{c['metrics']['N']}, step {_ms(t['step_time_median'])} ms median, "
                f"{_ms(t['step_time_p95'])} ms p95, RMSE "
                f"{c['metrics']['tracking_rmse']:.3g} m"
            )
    return lines


def markdown(doc: dict, path: str | Path, tol: float = DEFAULT_TOL) -> list[Path]:
    """The report: environment, command, both tables and the three plots (PNGs next to it,
    named after the report, 'results_pareto.png'; next to a README.md just 'pareto.png').
    Returns the files written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    written = []
    figures = []
    for panel, caption in (
        (
            "pareto",
            "Solve time against accuracy (re-simulation error), one panel per "
            "problem; marker size grows with N, the dashed line is the Pareto front.",
        ),
        ("scaling", "Median solve time and Ipopt iterations against N for each method."),
        (
            "closed_loop",
            "Closed loop: tracking RMSE against the per-step time (median, bar "
            "to the 95th percentile).",
        ),
    ):
        prefix = "" if path.stem.lower() == "readme" else f"{path.stem}_"
        png = plot(doc, path.with_name(f"{prefix}{panel}.png"), (panel,), tol)
        if png is not None:
            written.append(png)
            figures.append(f"![{panel}]({png.name})\n\n{caption}")
    env = doc["environment"]
    lines = [
        "# nmpc bench report",
        "",
        f"Command: `{doc['command']}`" if doc.get("command") else "",
        "",
        f"Run {doc['created']} in {doc['wall_time']:.0f} s with executor "
        f"`{doc['settings']['executor']}`, {doc['settings']['jobs']} job(s), on "
        f"{env['cpu']} ({env['cpu_count']} CPUs), {env['platform']}; Python {env['python']}, "
        f"CasADi {env['casadi']}, Ipopt {env['ipopt']}, MuJoCo {env['mujoco']}, "
        f"NumPy {env['numpy']}, SciPy {env['scipy']}"
        + (f", commit `{env['git_commit'][:10]}`" if env.get("git_commit") else "")
        + ".",
        "",
        "Times are wall-clock; every other figure is reproducible (two runs of the same "
        "matrix agree on it). `x base` is the median solve time (open loop) or step time "
        "(closed loop) over that of the hand-written CasADi formulation on the same problem "
        "and N. Accuracy: the optimal control re-simulated with DOP853 (tol 1e-10); `final "
        "err` is the final-state error, `path viol` the largest path-constraint violation "
        "between and at the grid points.",
        "",
    ]
    summary = best_summary(doc, tol)
    if summary:
        lines += ["## Best cells", ""] + [f"- {line}" for line in summary] + [""]
    opened, loops = open_rows(doc, tol), loop_rows(doc)
    if opened:
        lines += [
            f"## Open loop (best: fastest with accuracy error <= {tol:g} and objective "
            "within 1 % of the median at its N)",
            "",
            markdown_table(OPEN_COLUMNS, opened),
            "",
        ]
    if loops:
        lines += [
            "## Closed loop (best: smallest p95 step time within 10 % of the best RMSE)",
            "",
            markdown_table(LOOP_COLUMNS, loops),
            "",
        ]
    errors = [c for c in doc["cells"] if not c["ok"]]
    if errors:
        lines += ["## Cells that raised", ""] + [f"- `{c['id']}`: {c['error']}" for c in errors]
        lines.append("")
    if figures:
        lines += ["## Plots", ""] + [f + "\n" for f in figures]
    write_text_atomic(path, "\n".join(lines))
    written.insert(0, path)
    return written
