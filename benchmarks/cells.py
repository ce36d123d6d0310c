"""One benchmark cell: a JSON-able spec in, a JSON-able result out.

'run_cell(spec)' is a pure function of its spec (seeds fixed, no global state kept), so a
matrix of specs can be mapped over by any executor: a loop, a process pool, Ray or Dask.

A spec is '{"mode", "problem", "method", "N", "repeat", "options", "seed", "period", "solver",
"compiled"}':
'mode' 'open_loop' (one OCP solved cold: 'problem' from 'benchmarks.problems') or
'closed_loop' ('problem' is a scenario: 'quadrotor_hover', 'car_circle' or
'mujoco:VEHICLE/NAME'); 'method' a transcription spec ('collocation:degree=3,scheme=radau')
or 'baseline' (the hand-written CasADi formulation of 'benchmarks.baseline'; open loop
'baseline:transcription=ss|ms|dc', closed loop 'baseline:solver=fatrop' for fatrop with JIT);
'N' intervals (None: the problem's own); 'repeat' timed solves after one warm-up;
'options' solver options; 'period' the control period whose deadline a closed-loop step
must meet (None: the scenario's dt); 'solver' a solver spec ('ipopt', 'fatrop',
'sqp:qpsol=hpipm'); 'compiled' whether the NLP functions are compiled to C.

A result is '{"id", "spec", "ok", "error", "metrics", "timing"}': everything that depends on
the clock is in 'timing', so two runs agree on everything else. For that the closed-loop
cells solve without MPC's default wall-time cap (max_time=None, as the baseline does); their
timing counts the steps whose solve ('solve_misses') or whole step ('deadline_misses') took
longer than the period, and 'capped_steps' those stopped at an iteration cap of 'options'.
The default deadline itself is measured by 'benchmarks.deadline'.
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable

import casadi as ca
import numpy as np

from nmpc.transcription.interrupt import check as check_interrupt

from . import baseline
from .problems import MODEL_SCENARIOS, MUJOCO_PREFIX, get_problem, open_loop_x0, parse_mujoco

MODES = ("open_loop", "closed_loop")
BASELINE = "baseline"
#: the hand-written Fatrop MPC with JIT-compiled functions (closed loop)
FATROP_BASELINE = "baseline:solver=fatrop"
DEFAULTS = {
    "N": None,
    "repeat": 5,
    "options": {},
    "seed": 0,
    "period": None,
    "solver": "ipopt",
    "compiled": False,
}


def make_spec(mode: str, problem: str, method: str, **fields) -> dict:
    """A complete cell spec with defaults filled in."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    unknown = sorted(set(fields) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown cell fields {unknown}; fields are {sorted(DEFAULTS)}")
    return {
        "mode": mode,
        "problem": problem,
        "method": method,
        **{k: fields.get(k, v) for k, v in DEFAULTS.items()},
    }


def is_baseline(method: str) -> bool:
    """'baseline' or 'baseline:transcription=...'."""
    return method.partition(":")[0] == BASELINE


def cell_id(spec: dict) -> str:
    """'open_loop|cartpole_swingup|collocation:degree=3|N=50' (unique within a matrix; a
    solver other than Ipopt and compiled functions are added)."""
    N = "default" if spec["N"] is None else spec["N"]
    opts = ",".join(f"{k}={v}" for k, v in sorted(spec["options"].items()))
    extra = [f"solver={spec['solver']}"] if spec.get("solver", "ipopt") != "ipopt" else []
    extra += ["compiled"] if spec.get("compiled") else []
    return "|".join(
        [spec["mode"], spec["problem"], spec["method"], f"N={N}", *extra] + ([opts] if opts else [])
    )


def label(spec: dict) -> str:
    """The method as tables show it: 'multiple_shooting', 'multiple_shooting / fatrop (C)'."""
    solver = spec.get("solver", "ipopt")
    text = spec["method"] + ("" if solver == "ipopt" else f" / {solver}")
    return text + (" (C)" if spec.get("compiled") else "")


def run_cell(spec: dict) -> dict:
    """Run one cell; failures are results too ('ok' False, 'error' the message), but an
    interruption is not (Ctrl-C, or SIGTERM under 'transcription.interrupt.interruptible'):
    it raises 'Interrupted', whatever the solver or the integrator made of it."""
    random.seed(spec["seed"])
    np.random.seed(spec["seed"])
    start = time.perf_counter()
    try:
        metrics, timing = _runner(spec)(spec)
        ok, error = True, None
    except Exception as err:  # a benchmark reports a broken cell instead of stopping
        check_interrupt()
        metrics, timing, ok, error = {}, {}, False, f"{type(err).__name__}: {err}"
    check_interrupt()
    timing["cell_time"] = time.perf_counter() - start
    return jsonable(
        {
            "id": cell_id(spec),
            "spec": spec,
            "ok": ok,
            "error": error,
            "metrics": metrics,
            "timing": timing,
        }
    )


def _runner(spec: dict) -> Callable[[dict], tuple[dict, dict]]:
    baseline_cell = is_baseline(spec["method"])
    if spec["mode"] == "open_loop":
        return _baseline_open_loop if baseline_cell else _open_loop
    if spec["mode"] != "closed_loop":
        raise ValueError(f"mode must be one of {MODES}, got {spec['mode']!r}")
    if baseline_cell:
        return _baseline_closed_loop
    return _mujoco_loop if spec["problem"].startswith(MUJOCO_PREFIX) else _model_loop


# -- helpers -------------------------------------------------------------------------------
def jsonable(obj):
    """Plain JSON types: numpy scalars and arrays converted, non-finite floats as None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj


def nlp_size(w: ca.SX, g: ca.SX, f: ca.SX) -> dict:
    """Variables, constraints, nonzeros of the constraint Jacobian and of the full
    (symmetric) Hessian of the Lagrangian f + lam' g."""
    return baseline.nlp_size({"x": w, "g": g, "f": f})


def spread(times: list[float], prefix: str) -> dict:
    """Median, min, max and interquartile range of repeated timings."""
    a = np.asarray(times, float)
    q1, q3 = np.percentile(a, [25, 75])
    return {
        f"{prefix}_median": float(np.median(a)),
        f"{prefix}_min": float(a.min()),
        f"{prefix}_max": float(a.max()),
        f"{prefix}_iqr": float(q3 - q1),
    }


def _solver(spec: dict) -> str:
    return spec.get("solver", "ipopt")


def _solver_options(spec: dict) -> dict:
    return {"record_time": True, **spec["options"]}


def _fn_eval(stats: dict) -> float:
    return float(sum(v for k, v in stats.items() if k.startswith("t_wall_nlp_")))


# -- open loop -----------------------------------------------------------------------------
def _open_loop(spec: dict) -> tuple[dict, dict]:
    """Build once, one warm-up solve, 'repeat' timed solves from the same cold guess."""
    from nmpc.transcription import get_method, get_solver, resimulate
    from nmpc.transcription.guess import initial_guess
    from nmpc.transcription.nlp import nlp_parameters
    from nmpc.transcription.solution import Solution

    ocp = get_problem(spec["problem"])
    N = spec["N"] or ocp.meta.get("N", 50)
    start = time.perf_counter()
    method = get_method(spec["method"], N=N)
    nlp = method.transcribe(ocp)
    plugin = get_solver(_solver(spec), **_solver_options(spec))
    solver = plugin.prepare(nlp, compiled=bool(spec.get("compiled")))
    build = time.perf_counter() - start
    x0 = open_loop_x0(ocp)
    p = nlp_parameters(nlp, x0, None, None)
    w0 = initial_guess(nlp, x0)
    results = [solver.solve(p, w0.copy()) for _ in range(spec["repeat"] + 1)]
    res = results[-1]
    sol = Solution.from_result(nlp, res, p, build, repr(plugin))
    final_error = path_violation = None
    if np.all(np.isfinite(res.w)):
        acc = resimulate(sol)
        final_error, path_violation = acc.final_error, acc.path_violation
    metrics = {
        "N": N,
        "method_repr": repr(method),
        "objective": res.f,
        "success": res.success,
        "status": res.status,
        "iterations": res.iterations,
        "constraint_violation": sol.constraint_violation,
        "final_error": final_error,
        "path_violation": path_violation,
        **nlp_size(nlp.w, nlp.g, nlp.f),
    }
    timed = results[1:]
    timing = {
        "build_time": build,
        "first_solve_time": results[0].solve_time,
        **spread([r.solve_time for r in timed], "solve_time"),
        "solve_times": [r.solve_time for r in timed],
        "nlpsol_time_median": float(
            np.median([r.stats.get("t_wall_total", np.nan) for r in timed])
        ),
        "fn_eval_time_median": float(np.median([_fn_eval(r.stats) for r in timed])),
    }
    return metrics, timing


def _baseline_open_loop(spec: dict) -> tuple[dict, dict]:
    from nmpc.transcription.base import parse_spec

    name = spec["problem"]
    if name not in baseline.BASELINE_PROBLEMS:
        raise ValueError(f"no baseline for {name!r}; baselines: {list(baseline.BASELINE_PROBLEMS)}")
    transcription = parse_spec(spec["method"])[1].get("transcription", "ms")
    N = spec["N"] or get_problem(name).meta.get("N", 50)
    r = baseline.open_loop(name, N, transcription, spec["repeat"], spec["options"])
    metrics = {
        "N": N,
        "method_repr": f"plain CasADi ({transcription})",
        "objective": r["objective"],
        "success": r["success"],
        "status": r["status"],
        "iterations": r["iterations"],
        "constraint_violation": r["constraint_violation"],
        "final_error": r["final_error"],
        "path_violation": None,
        **r["size"],
    }
    timing = {
        "build_time": r["build_time"],
        "first_solve_time": r["first_solve_time"],
        **spread(r["solve_times"], "solve_time"),
        "solve_times": r["solve_times"],
        "nlpsol_time_median": float(np.median(r["t_wall_total"])),
        "fn_eval_time_median": float(np.median(r["t_wall_fn_eval"])),
    }
    return metrics, timing


# -- closed loop ---------------------------------------------------------------------------
def _problems_check(name: str, t: np.ndarray, x: np.ndarray, ref: np.ndarray) -> bool:
    """benchmarks/PROBLEMS.md's pass criteria of P2 (final position and speed within 0.02) and
    P3 (for t >= 5 s, position error < 0.1 m and | |p| - R | < 0.05 m)."""
    if name == "quadrotor_hover":
        return bool(
            np.linalg.norm(x[-1, :3] - ref[-1, :3]) < 0.02 and np.linalg.norm(x[-1, 3:6]) < 0.02
        )
    late = t >= 5.0 - 1e-9
    err = np.linalg.norm(x[late, :2] - ref[late, :2], axis=1)
    radius = np.abs(np.linalg.norm(x[late, :2], axis=1) - 2.0)
    return bool(err.max() < 0.1 and radius.max() < 0.05)


def _model_reference(ocp) -> Callable[[np.ndarray], np.ndarray]:
    meta = ocp.meta
    if "xr" in meta:
        return meta["xr"]
    return lambda t: np.tile(meta["xref"], (len(np.atleast_1d(t)), 1))


def _tracking_metrics(name: str, ocp, t, x, u, ref, position: list[int]) -> dict:
    """J_cl = sum_i l(x_i, u_i, xr(t_i)) with the problem's Q, R; position RMSE and final
    position error; benchmarks/PROBLEMS.md's check."""
    meta = ocp.meta
    uref = meta["ur"] if "ur" in meta else meta["uref"]
    E, dU = x[:-1] - ref[:-1], u - uref
    J = np.einsum("ij,jk,ik->", E, meta["Q"], E) + np.einsum("ij,jk,ik->", dU, meta["R"], dU)
    e = x[:, position] - ref[:, position]
    return {
        "closed_loop_cost": float(J),
        "tracking_rmse": float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
        "final_position_error": float(np.linalg.norm(e[-1])),
        "check_passed": _problems_check(name, t, x, ref),
    }


def _step_metrics(
    success,
    fallback,
    iterations,
    solve_time,
    step_time,
    period: float,
    margins: np.ndarray | None,
    capped=None,
) -> tuple[dict, dict]:
    """Per-step solver statistics (deterministic unless a time cap is hit) and per-step
    timings; 'capped' flags the steps whose solve stopped at its cap (none by default)."""
    capped = np.zeros(len(step_time), bool) if capped is None else np.asarray(capped, bool)
    it = np.asarray(iterations, float)
    solve, step = np.asarray(solve_time, float), np.asarray(step_time, float)
    viol = 0.0 if margins is None or margins.size == 0 else float(max(0.0, -margins.min()))
    nviol = 0 if margins is None or margins.size == 0 else int(np.sum(margins.min(axis=1) < -1e-6))
    metrics = {
        "steps": len(step),
        "failed_steps": int(np.sum(~np.asarray(success, bool) & ~capped)),
        "fallback_steps": int(np.sum(np.asarray(fallback, bool))),
        "max_violation": viol,
        "violation_steps": nviol,
        "iterations_median": float(np.median(it)),
        "iterations_mean": float(it.mean()),
        "iterations_max": int(it.max()),
    }
    over = step - solve
    timing = {
        "solve_time_median": float(np.median(solve)),
        "solve_time_p95": float(np.percentile(solve, 95)),
        "solve_time_max": float(solve.max()),
        "step_time_median": float(np.median(step)),
        "step_time_p95": float(np.percentile(step, 95)),
        "step_time_max": float(step.max()),
        "overhead_median": float(np.median(over)),
        "overhead_p95": float(np.percentile(over, 95)),
        "period": period,
        "deadline_misses": int(np.sum(step > period)),
        "solve_misses": int(np.sum(solve > period)),
        "capped_steps": int(np.sum(capped)),
    }
    return metrics, timing


def _trace_metrics(trace, period: float) -> tuple[dict, dict]:
    margins = trace.margins[:-1] if trace.margins is not None else None
    return _step_metrics(
        trace.success,
        trace.fallback,
        trace.iterations,
        trace.solve_time,
        trace.step_time,
        period,
        margins,
        trace.capped if trace.capped.size == trace.steps else None,
    )


def _model_loop(spec: dict) -> tuple[dict, dict]:
    """P2 or P3 closed against the RK4 model plant with 10 substeps (benchmarks/PROBLEMS.md)."""
    from nmpc.mpc import MPC, ModelPlant, closed_loop
    from nmpc.ocp.library import get_problem

    name = spec["problem"]
    if name not in MODEL_SCENARIOS:
        raise ValueError(
            f"unknown scenario {name!r}; model-plant scenarios: "
            f"{sorted(MODEL_SCENARIOS)}, MuJoCo ones: mujoco:VEHICLE/NAME"
        )
    cfg = MODEL_SCENARIOS[name]
    ocp = get_problem(name)
    N, dt = spec["N"] or ocp.meta["N"], ocp.meta["dt"]
    start = time.perf_counter()
    ctrl = MPC(
        ocp,
        spec["method"],
        N=N,
        dt=dt,
        solver=_solver(spec),
        compiled=bool(spec.get("compiled")),
        options=_solver_options(spec),
        max_time=None,
    )
    build = time.perf_counter() - start
    plant = ModelPlant(ocp, integrator="rk4", substeps=10, seed=spec["seed"])
    plant.reset(ocp.meta["x0"])
    ref_fn = _model_reference(ocp)
    start = time.perf_counter()
    trace = closed_loop(ctrl, plant, steps=cfg["steps"], reference=ref_fn)
    loop = time.perf_counter() - start
    metrics, timing = _trace_metrics(trace, spec["period"] or dt)
    metrics.update(
        N=N,
        method_repr=repr(ctrl.method),
        **_tracking_metrics(name, ocp, trace.t, trace.x, trace.u, trace.ref, cfg["position"]),
        **nlp_size(ctrl.nlp.w, ctrl.nlp.g, ctrl.nlp.f),
    )
    timing.update(build_time=build, loop_time=loop)
    return metrics, timing


def _baseline_closed_loop(spec: dict) -> tuple[dict, dict]:
    from nmpc.ocp.library import get_problem
    from nmpc.transcription.base import parse_spec

    name = spec["problem"]
    if name not in MODEL_SCENARIOS:
        raise ValueError(
            f"no closed-loop baseline for {name!r}; baselines: {sorted(MODEL_SCENARIOS)}"
        )
    ocp = get_problem(name)
    N, dt = spec["N"] or ocp.meta["N"], ocp.meta["dt"]
    solver = parse_spec(spec["method"])[1].get("solver", "ipopt")
    start = time.perf_counter()
    r = baseline.closed_loop(
        name, N, dt, MODEL_SCENARIOS[name]["steps"], spec["options"], solver=solver
    )
    loop = time.perf_counter() - start - r["build_time"]
    steps = r["steps"]
    u = r["u"]
    margins = np.hstack([r["u_ub"] - u, u - r["u_lb"]])
    metrics, timing = _step_metrics(
        [s["success"] for s in steps],
        [False] * len(steps),
        [s["iterations"] for s in steps],
        [s["solve_time"] for s in steps],
        r["step_time"],
        spec["period"] or dt,
        margins,
    )
    metrics.update(
        N=N,
        method_repr="plain CasADi (ms)" if solver == "ipopt" else "plain CasADi fatrop + JIT",
        **_tracking_metrics(
            name, ocp, r["t"], r["x"], u, r["ref"], MODEL_SCENARIOS[name]["position"]
        ),
        **r["size"],
    )
    timing.update(build_time=r["build_time"], loop_time=loop)
    return metrics, timing


def _mujoco_loop(spec: dict) -> tuple[dict, dict]:
    """A 'sims.scenarios' scenario run by 'sims.runner.run' (offset-free MPC on the EKF's
    state and disturbance estimate, at most 100 iterations per step), with the cell's method,
    N and Ipopt options; the tracking RMSE is that of the true plant positions over the
    scenario's window."""
    from nmpc.sims import runner, scenarios

    vehicle, name = parse_mujoco(spec["problem"])
    scn = scenarios.build(vehicle, name, scenarios.Mismatch(seed=spec["seed"]))
    N = spec["N"] or scn.N
    run = runner.run(
        scn,
        spec["method"],
        N,
        options=_solver_options(spec),
        solver=_solver(spec),
        compiled=bool(spec.get("compiled")),
        max_time=None,
    )
    trace, mpc, build, loop = run.trace, run.controller, run.build_time, run.wall_time
    xs = run.true_x
    metrics, timing = _trace_metrics(trace, spec["period"] or scn.dt)
    e = xs[-1, scn.position] - trace.ref[-1, scn.position]
    metrics.update(
        N=N,
        method_repr=repr(mpc.method),
        closed_loop_cost=None,
        tracking_rmse=run.rmse(),
        final_position_error=float(np.linalg.norm(e)),
        check_passed=None,
        outcome=run.outcome,
        **nlp_size(mpc.nlp.w, mpc.nlp.g, mpc.nlp.f),
    )
    timing.update(build_time=build, loop_time=loop)
    return metrics, timing
