"""The speed targets of issue 10, measured as ratios against hand-written CasADi in one run.

Every closed loop is repeated (nmpc and the baseline interleaved, so both see the same load);
a step's time is its minimum over the repeats, a loop's time the median over its steps. The
machine load (os.getloadavg) is reported before and after.

  1  default MPC (Ipopt) per step / hand-written Ipopt per step, P2 and P3 (target <= 0.5)
  2  fatrop with compiled functions / hand-written fatrop + JIT, P2 and P3 (target <= 1.0)
  3  Python overhead of the default MPC step (step - solver call), median on P2 (<= 50 us)
  4  build time of a compiled P2 controller in a fresh process, its library cached (< 1 s)
  5  repeated P1 solves of a prepared solver / repeated hand-written nlpsol calls, fastest of
     each (<= 1.1)
  6  single-shooting build, cart-pole, N = 200, 4 RK4 substeps: time and peak memory in a
     subprocess (< 5 s, < 1 GB; stopped at 60 s or 2 GB)
  7  iLQR on P3: median and p95 step (< 2 ms, < 10 ms)
  8  first (cold) MPC step on P3: its Ipopt iterations / a default cold Ipopt solve's (== 1)

and of issue 11 (the real-time iteration, solver='rti', compiled, against the hand-written
Ipopt loop and the converged nmpc Ipopt MPC, with RTI on the condensed QP beside it, all
interleaved):

  9  RTI on P2 per step / hand-written Ipopt per step (<= 0.05, moonshot 0.035), the
     closed-loop cost within 2 % of the converged Ipopt MPC's, the setpoint reached
     (final |p - p_ref| < 0.02 m and speed < 0.02 m/s, benchmarks/PROBLEMS.md's check)
 10  RTI on P3 per step / hand-written Ipopt per step (<= 0.08), the cost within 2 %

The feedback latency (the QP with the measured state, the control out) is reported beside
the whole step (preparation plus feedback).

    python -m nmpc.benchmarks.targets [--repeat 3] [--out targets.json] [--only rti]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap
import time

import numpy as np

from . import baseline
from .problems import MODEL_SCENARIOS

LOOPS = ("quadrotor_hover", "car_circle")


def _loop_cost(ocp, tr) -> float:
    """J_cl = sum_i l(x_i, u_i, xr(t_i)) with the problem's Q and R."""
    m = ocp.meta
    ref = m["xr"](tr.t) if "xr" in m else np.tile(m["xref"], (len(tr.t), 1))
    uref = m["ur"] if "ur" in m else m["uref"]
    E, dU = tr.x[:-1] - ref[:-1], tr.u - uref
    return float(np.einsum("ij,jk,ik->", E, m["Q"], E) + np.einsum("ij,jk,ik->", dU, m["R"], dU))


def _nmpc_loop(ctrl, ocp, name: str) -> dict:
    from nmpc.mpc import ModelPlant, closed_loop

    ctrl.reset()
    plant = ModelPlant(ocp, integrator="rk4", substeps=10)
    plant.reset(ocp.meta["x0"])
    tr = closed_loop(ctrl, plant, steps=MODEL_SCENARIOS[name]["steps"])
    return {
        "step": tr.step_time,
        "solve": tr.solve_time,
        "iterations": tr.iterations,
        "cost": _loop_cost(ocp, tr),
        "failed": int((~tr.success).sum()),
        "feedback": tr.feedback_time,
        "fallback": sum(status.startswith("fallback") for status in tr.status),
        "x_final": tr.x[-1],
    }


def _baseline_loop(mpc, name: str) -> dict:
    r = baseline.closed_loop(name, mpc=mpc)
    return {
        "step": r["step_time"],
        "solve": np.array([s["solve_time"] for s in r["steps"]]),
        "iterations": np.array([s["iterations"] for s in r["steps"]]),
        "cost": r["closed_loop_cost"],
        "failed": sum(not s["success"] for s in r["steps"]),
    }


def _summary(runs: list[dict]) -> dict:
    """Per-step minimum over the repeats, then the median over the steps."""
    step = np.min([r["step"] for r in runs], axis=0)
    over = np.min([r["step"] - r["solve"] for r in runs], axis=0)
    return {
        "step_median": float(np.median(step)),
        "step_p95": float(np.percentile(step, 95)),
        "overhead_median": float(np.median(over)),
        "iterations_median": float(np.median(runs[0]["iterations"])),
        "cost": runs[0]["cost"],
        "failed": runs[0]["failed"],
    }


def compare_loops(name: str, solver: str, repeat: int) -> dict:
    """nmpc (Ipopt interpreted, or fatrop compiled) against its hand-written baseline, and
    (for Ipopt) nmpc with compiled functions too."""
    from nmpc.mpc import MPC
    from nmpc.ocp.library import get_problem

    ocp = get_problem(name)
    N, dt = ocp.meta["N"], ocp.meta["dt"]
    start = time.perf_counter()
    ctrl = MPC(ocp, "multiple_shooting", N=N, dt=dt, solver=solver, compiled=solver != "ipopt")
    build = time.perf_counter() - start
    extra = MPC(ocp, "multiple_shooting", N=N, dt=dt, compiled=True) if solver == "ipopt" else None
    base = baseline.BaselineMPC(baseline.tracking_problem(name), N, dt, solver=solver)
    ours, theirs, compiled = [], [], []
    for _ in range(repeat):
        ours.append(_nmpc_loop(ctrl, ocp, name))
        theirs.append(_baseline_loop(base, name))
        if extra is not None:
            compiled.append(_nmpc_loop(extra, ocp, name))
    a, b = _summary(ours), _summary(theirs)
    return {
        "nmpc": {**a, "build_time": build},
        "baseline": {**b, "build_time": base.build_time},
        **({"nmpc_compiled": _summary(compiled)} if compiled else {}),
        "ratio": a["step_median"] / b["step_median"],
        "cost_gap": abs(a["cost"] - b["cost"]) / abs(b["cost"]),
    }


def compare_rti(name: str, repeat: int) -> dict:
    """RTI (compiled; HPIPM, and the condensed QP with daqp) against the hand-written Ipopt
    loop and nmpc's converged Ipopt MPC."""
    from nmpc.mpc import MPC
    from nmpc.ocp.library import get_problem

    ocp = get_problem(name)
    N, dt = ocp.meta["N"], ocp.meta["dt"]
    start = time.perf_counter()
    rti = MPC(ocp, "multiple_shooting", N=N, dt=dt, solver="rti", compiled=True)
    build = time.perf_counter() - start
    condensed = MPC(
        ocp, "multiple_shooting", N=N, dt=dt, solver="rti:qp='condensed'", compiled=True
    )
    ipopt = MPC(ocp, "multiple_shooting", N=N, dt=dt)
    base = baseline.BaselineMPC(baseline.tracking_problem(name), N, dt, solver="ipopt")
    ours, theirs, converged, dense = [], [], [], []
    for _ in range(repeat):
        ours.append(_nmpc_loop(rti, ocp, name))
        theirs.append(_baseline_loop(base, name))
        converged.append(_nmpc_loop(ipopt, ocp, name))
        dense.append(_nmpc_loop(condensed, ocp, name))
    a, b, c, d = _summary(ours), _summary(theirs), _summary(converged), _summary(dense)
    for summary, runs in ((a, ours), (d, dense)):
        feedback = np.min([r["feedback"] for r in runs], axis=0)
        summary.update(
            feedback_median=float(np.nanmedian(feedback)),
            feedback_p95=float(np.nanpercentile(feedback, 95)),
            fallback=runs[0]["fallback"],
        )
    a["build_time"] = build
    x = ours[0]["x_final"]
    out = {"nmpc": a, "baseline": b, "ipopt": c, "condensed": d}
    out["ratio"] = a["step_median"] / b["step_median"]
    out["feedback_ratio"] = a["feedback_median"] / b["step_median"]
    out["cost_gap"] = (a["cost"] - c["cost"]) / abs(c["cost"])
    if name == "quadrotor_hover":
        error = float(np.linalg.norm(x[:3] - ocp.meta["xref"][:3]))
        out["reached"] = bool(error < 0.02 and np.linalg.norm(x[3:6]) < 0.02)
        out["final_error"] = error
    return out


def second_start(name: str = "quadrotor_hover") -> dict:
    """Build a compiled fatrop controller twice, each in a fresh process: the first fills
    the cache (if needed), the second's constructor time is the target's."""
    script = textwrap.dedent(
        f"""
        import json, time
        t0 = time.perf_counter()
        from nmpc.mpc import MPC
        from nmpc.ocp.library import get_problem
        from nmpc.transcription import codegen
        ocp = get_problem({name!r})
        t1 = time.perf_counter()
        MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver="fatrop", compiled=True)
        t2 = time.perf_counter()
        print(json.dumps({{"import": t1 - t0, "build": t2 - t1,
                          "compilations": codegen.compilations()}}))
        """
    )
    runs = []
    for _ in range(2):
        out = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, check=True
        )
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return {"first": runs[0], "second": runs[1]}


def prepared_repeats(repeat: int) -> dict:
    """P1 (MS, N = 50) solved 'repeat' times from its cold guess: a prepared OCPSolver
    against the hand-written nlpsol called with the same arguments each time, interleaved;
    the ratio of the fastest solves (the least disturbed by the load)."""
    import casadi as ca

    from nmpc.ocp.library import get_problem
    from nmpc.transcription import prepare

    prepared = prepare(get_problem("cartpole_swingup"), "multiple_shooting", N=50)
    pb = baseline.swingup_problem("ms", 50)
    solver = ca.nlpsol("baseline", "ipopt", pb.nlp, baseline._options(None))
    args = dict(x0=pb.w0, lbx=pb.lbx, ubx=pb.ubx, lbg=pb.lbg, ubg=pb.ubg)
    ours, theirs = [], []
    for _ in range(repeat):
        start = time.perf_counter()
        sol = prepared.solve()
        ours.append(time.perf_counter() - start)
        start = time.perf_counter()
        solver(**args)
        theirs.append(time.perf_counter() - start)
    a, b = float(np.min(ours)), float(np.min(theirs))
    return {
        "prepared_min": a,
        "nlpsol_min": b,
        "prepared_median": float(np.median(ours)),
        "nlpsol_median": float(np.median(theirs)),
        "ratio": a / b,
        "iterations": [sol.iterations, int(solver.stats()["iter_count"])],
    }


def single_shooting_build(timeout: float = 60.0, memory: int = 2 << 30) -> dict:
    """Build time and peak resident memory of single shooting on the cart-pole at N = 200
    with 4 RK4 substeps (NLP and Ipopt solver), in a subprocess stopped when it passes
    ``timeout`` seconds or ``memory`` bytes (the machine is shared)."""
    script = textwrap.dedent(
        """
        import json, resource, time
        from nmpc.ocp.library import get_problem
        from nmpc.transcription import prepare
        ocp = get_problem("cartpole_swingup")
        t = time.perf_counter()
        prepare(ocp, "single_shooting", N=200, substeps=4)
        build = time.perf_counter() - t
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        print(json.dumps({"build_time": build, "peak_memory": rss}))
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    start, peak = time.perf_counter(), 0
    while proc.poll() is None:
        peak = max(peak, _resident(proc.pid))
        elapsed = time.perf_counter() - start
        if elapsed > timeout or peak > memory:
            proc.kill()
            proc.wait()
            why = f"over {timeout:.0f} s" if elapsed > timeout else f"over {memory / 2**30:.0f} GB"
            return {"build_time": None, "peak_memory": peak, "error": f"stopped: {why}"}
        time.sleep(0.1)
    out, err = proc.communicate()
    if proc.returncode != 0:
        tail = (err.strip().splitlines() or [""])[-1]
        return {"build_time": None, "peak_memory": peak, "error": f"failed: {tail[:120]}"}
    return json.loads(out.strip().splitlines()[-1])


def _resident(pid: int) -> int:
    """A process's resident memory in bytes (0 where /proc is not there)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def ilqr_loop(repeat: int) -> dict:
    """iLQR on P3's closed loop."""
    from nmpc.mpc import ModelPlant, closed_loop
    from nmpc.mpc.ilqr import ILQR
    from nmpc.ocp.library import get_problem

    ocp = get_problem("car_circle")
    ctrl = ILQR(ocp, N=20, dt=0.05)
    steps = []
    for _ in range(repeat):
        ctrl.reset()
        plant = ModelPlant(ocp, integrator="rk4", substeps=10)
        plant.reset(ocp.meta["x0"])
        steps.append(closed_loop(ctrl, plant, steps=MODEL_SCENARIOS["car_circle"]["steps"]))
    step = np.min([tr.step_time for tr in steps], axis=0)
    return {"median": float(np.median(step)), "p95": float(np.percentile(step, 95))}


def cold_first_step() -> dict:
    """P3: the MPC's first step against a default cold solve of the same NLP."""
    from nmpc.mpc import MPC
    from nmpc.ocp.library import get_problem
    from nmpc.transcription import solve

    ocp = get_problem("car_circle")
    x0 = ocp.meta["x0"]
    ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05)
    ctrl.step(x0, 0.0)
    sol = solve(ocp, "multiple_shooting", N=20, x0=x0, t0=0.0)
    return {"mpc_first_step": ctrl.last.iterations, "cold_solve": sol.iterations}


def run(repeat: int = 3, only: str | None = None) -> dict:
    """Every target in one run (only='rti': targets 9 and 10)."""
    load = [os.getloadavg()]
    out: dict = {"repeat": repeat}
    for name in LOOPS:
        out[f"rti_{name}"] = compare_rti(name, repeat)
    if only == "rti":
        load.append(os.getloadavg())
        out["load"] = {"before": list(load[0]), "after": list(load[1]), "cpus": os.cpu_count()}
        return out
    for name in LOOPS:
        out[f"ipopt_{name}"] = compare_loops(name, "ipopt", repeat)
        out[f"fatrop_{name}"] = compare_loops(name, "fatrop", repeat)
    out["second_start"] = second_start()
    out["prepared"] = prepared_repeats(20 * repeat)
    out["single_shooting"] = single_shooting_build()
    out["ilqr"] = ilqr_loop(repeat)
    out["cold_step"] = cold_first_step()
    load.append(os.getloadavg())
    out["load"] = {"before": list(load[0]), "after": list(load[1]), "cpus": os.cpu_count()}
    return out


def _ms(v) -> str:
    return "-" if v is None else f"{1e3 * v:.2f} ms"


def rti_rows(r: dict) -> list[tuple[str, str, str, str]]:
    """(target, measured, goal, met) rows of targets 9 and 10."""
    rows = []
    for i, (name, short, goal) in enumerate(
        (("quadrotor_hover", "P2", 0.05), ("car_circle", "P3", 0.08)), start=9
    ):
        c = r[f"rti_{name}"]
        n = c["nmpc"]
        reached = c.get("reached", True)
        met = c["ratio"] <= goal and abs(c["cost_gap"]) <= 0.02 and reached
        where = f", setpoint {'reached' if reached else 'NOT reached'}" if "reached" in c else ""
        rows.append(
            (
                f"{i}. RTI {short} per step / hand-written Ipopt",
                f"{c['ratio']:.3f}x ({_ms(n['step_median'])} / {_ms(c['baseline']['step_median'])}"
                f"; feedback {_ms(n['feedback_median'])} = {c['feedback_ratio']:.3f}x; "
                f"J_cl {c['cost_gap']:+.2%} of converged Ipopt MPC{where}; "
                f"{n['fallback']} fallback steps)",
                f"<= {goal}x{' (moonshot 0.035x)' if short == 'P2' else ''}, J_cl within 2 %",
                "yes" if met else "NO",
            )
        )
    return rows


def table(r: dict) -> list[tuple[str, str, str, str]]:
    """(target, measured, goal, met) rows."""
    ms = _ms
    rows = []
    for i, (solver, goal) in enumerate((("ipopt", 0.5), ("fatrop", 1.0)), start=1):
        for name, short in zip(LOOPS, ("P2", "P3"), strict=True):
            c = r[f"{solver}_{name}"]
            rows.append(
                (
                    f"{i}. {solver} {short} per step / hand-written"
                    + (" fatrop + JIT" if solver == "fatrop" else " Ipopt"),
                    f"{c['ratio']:.2f}x ({ms(c['nmpc']['step_median'])} / "
                    f"{ms(c['baseline']['step_median'])}; J_cl gap {c['cost_gap']:.0e})",
                    f"<= {goal}x, J_cl to 1e-6",
                    "yes" if c["ratio"] <= goal and c["cost_gap"] <= 1e-6 else "NO",
                )
            )
    over = r["ipopt_quadrotor_hover"]["nmpc"]["overhead_median"]
    rows.append(
        (
            "3. Python overhead per step, P2",
            f"{over * 1e6:.0f} us",
            "<= 50 us",
            "yes" if over <= 50e-6 else "NO",
        )
    )
    b = r["second_start"]["second"]["build"]
    rows.append(("4. second start, compiled P2", f"{b:.2f} s", "< 1 s", "yes" if b < 1 else "NO"))
    p = r["prepared"]
    rows.append(
        (
            "5. prepared P1 solve / hand-written nlpsol",
            f"{p['ratio']:.2f}x ({ms(p['prepared_min'])} / {ms(p['nlpsol_min'])}, "
            f"iterations {p['iterations'][0]} / {p['iterations'][1]})",
            "<= 1.1x",
            "yes" if p["ratio"] <= 1.1 else "NO",
        )
    )
    s = r["single_shooting"]
    if s.get("build_time") is None:
        rows.append(("6. single shooting N=200, 4 substeps", s["error"], "< 5 s, < 1 GB", "NO"))
    else:
        ok = s["build_time"] < 5 and s["peak_memory"] < 1 << 30
        rows.append(
            (
                "6. single shooting N=200, 4 substeps",
                f"{s['build_time']:.1f} s, {s['peak_memory'] / 2**30:.2f} GB",
                "< 5 s, < 1 GB",
                "yes" if ok else "NO",
            )
        )
    il = r["ilqr"]
    rows.append(
        (
            "7. iLQR P3 step median / p95",
            f"{ms(il['median'])} / {ms(il['p95'])}",
            "< 2 ms / < 10 ms",
            "yes" if il["median"] < 2e-3 and il["p95"] < 10e-3 else "NO",
        )
    )
    c = r["cold_step"]
    rows.append(
        (
            "8. P3 first MPC step / cold solve iterations",
            f"{c['mpc_first_step']} / {c['cold_solve']}",
            "equal",
            "yes" if c["mpc_first_step"] == c["cold_solve"] else "NO",
        )
    )
    return rows + rti_rows(r)


def step_rows(r: dict) -> list[str]:
    """Per-step time, the part outside the solver call and the iterations of each loop."""
    lines = [
        "| MS N = 20, per step | P2 ms (iterations) | P2 outside the solver | P3 ms (iterations) "
        "| P3 outside the solver |",
        "|---|---|---|---|---|",
    ]
    for label, solver, side in (
        ("nmpc default (Ipopt)", "ipopt", "nmpc"),
        ("nmpc Ipopt, compiled=True", "ipopt", "nmpc_compiled"),
        ("hand-written CasADi nlpsol + Ipopt", "ipopt", "baseline"),
        ("nmpc fatrop, compiled=True", "fatrop", "nmpc"),
        ("hand-written CasADi fatrop + JIT", "fatrop", "baseline"),
    ):
        cells = []
        for name in LOOPS:
            c = r[f"{solver}_{name}"][side]
            step = f"{1e3 * c['step_median']:.2f} ({c['iterations_median']:g} it)"
            cells += [step, f"{1e6 * c['overhead_median']:.0f} us"]
        lines.append(f"| {label} | {' | '.join(cells)} |")
    return lines


def rti_step_rows(r: dict) -> list[str]:
    """Per-step time and feedback latency of RTI beside the converged loops."""
    lines = [
        "| MS N = 20, per step | P2 step ms | P2 feedback ms | P3 step ms | P3 feedback ms |",
        "|---|---|---|---|---|",
    ]
    for label, side in (
        ("nmpc rti, compiled=True", "nmpc"),
        ("nmpc rti:qp='condensed', compiled=True", "condensed"),
        ("nmpc default (Ipopt)", "ipopt"),
        ("hand-written CasADi nlpsol + Ipopt", "baseline"),
    ):
        cells = []
        for name in LOOPS:
            c = r[f"rti_{name}"][side]
            fb = c.get("feedback_median")
            cells += [f"{1e3 * c['step_median']:.3f}", "-" if fb is None else f"{1e3 * fb:.3f}"]
        lines.append(f"| {label} | {' | '.join(cells)} |")
    return lines


def markdown(r: dict) -> str:
    """The tables as markdown, with the load they were measured under."""
    full = "cold_step" in r
    lines = [*step_rows(r), ""] if full else []
    lines += [*rti_step_rows(r), ""]
    lines += ["| target | measured | goal | met |", "|---|---|---|---|"]
    lines += [f"| {' | '.join(row)} |" for row in (table(r) if full else rti_rows(r))]
    ld = r["load"]
    lines.append("")
    lines.append(
        f"Load average (1, 5, 15 min) {ld['before'][0]:.1f}, {ld['before'][1]:.1f}, "
        f"{ld['before'][2]:.1f} before and {ld['after'][0]:.1f}, {ld['after'][1]:.1f}, "
        f"{ld['after'][2]:.1f} after, on {ld['cpus']} CPUs; {r['repeat']} repeats."
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m nmpc.benchmarks.targets", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--repeat", type=int, default=3, help="identical closed loops each")
    parser.add_argument("--out", default=None, help="write the measurements (.json)")
    parser.add_argument("--only", choices=["rti"], default=None, help="run targets 9-10 only")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        raise SystemExit("--repeat must be at least 1")
    result = run(args.repeat, args.only)
    print(markdown(result))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(result, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
