"""The Ipopt solve: one ``nlpsol`` per NLP, built once and called many times."""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .nlp import NLP

#: nlpsol options that are not Ipopt's own (everything else goes to Ipopt).
CASADI_OPTIONS = {
    "expand",
    "jit",
    "jit_options",
    "compiler",
    "error_on_fail",
    "print_time",
    "calc_lam_p",
    "calc_lam_x",
    "bound_consistency",
    "verbose",
    "record_time",
}


@dataclass
class SolveResult:
    """What one Ipopt call returned."""

    w: np.ndarray
    f: float
    g: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    success: bool
    status: str
    iterations: int
    solve_time: float
    stats: dict


def solver_options(options: dict | None, verbose: bool = False) -> dict:
    """nlpsol options: quiet by default; keys 'ipopt.name' or bare Ipopt names go to Ipopt."""
    opts: dict = {"print_time": False, "ipopt": {"print_level": 5 if verbose else 0, "sb": "yes"}}
    for key, value in (options or {}).items():
        if key.startswith("ipopt."):
            opts["ipopt"][key[6:]] = value
        elif key in CASADI_OPTIONS:
            opts[key] = value
        else:
            opts["ipopt"][key] = value
    return opts


class IpoptSolver:
    """Ipopt on an NLP: ``solve(p, w0, lam_x0, lam_g0)`` never raises a CasADi error.

    Success is Ipopt's 'Solve_Succeeded' or 'Solved_To_Acceptable_Level' (its acceptable
    tolerances, 'acceptable_tol' and friends); the status string tells them apart.
    """

    def __init__(self, nlp: NLP, options: dict | None = None, verbose: bool = False) -> None:
        self.nlp = nlp
        start = time.perf_counter()
        problem = {"x": nlp.w, "f": nlp.f, "g": nlp.g, "p": nlp.p}
        opts = solver_options(options, verbose)
        if nlp.hess_lag is not None and not opts.get("expand"):
            opts["hess_lag"] = nlp.hess_lag
        self.solver = ca.nlpsol("nmpc", "ipopt", problem, opts)
        self.build_time = time.perf_counter() - start

    def solve(
        self,
        p: np.ndarray,
        w0: np.ndarray,
        lam_x0: np.ndarray | None = None,
        lam_g0: np.ndarray | None = None,
        lbw: np.ndarray | None = None,
        ubw: np.ndarray | None = None,
    ) -> SolveResult:
        nlp = self.nlp
        args = dict(
            x0=w0,
            p=p,
            lbx=nlp.lbw if lbw is None else lbw,
            ubx=nlp.ubw if ubw is None else ubw,
            lbg=nlp.lbg,
            ubg=nlp.ubg,
        )
        if lam_x0 is not None:
            args["lam_x0"] = lam_x0
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        start = time.perf_counter()
        try:
            out = self.solver(**args)
        except RuntimeError as err:  # evaluation errors surface here
            elapsed = time.perf_counter() - start
            nan = np.full(nlp.nw, np.nan)
            return SolveResult(
                nan,
                np.nan,
                np.full(nlp.ng, np.nan),
                nan,
                np.full(nlp.ng, np.nan),
                False,
                f"Error: {str(err).splitlines()[0][:200]}",
                0,
                elapsed,
                {},
            )
        elapsed = time.perf_counter() - start
        stats = self.solver.stats()
        return SolveResult(
            w=np.array(out["x"]).ravel(),
            f=float(out["f"]),
            g=np.array(out["g"]).ravel(),
            lam_x=np.array(out["lam_x"]).ravel(),
            lam_g=np.array(out["lam_g"]).ravel(),
            success=bool(stats.get("success", False))
            or stats.get("return_status") == "Solved_To_Acceptable_Level",
            status=str(stats.get("return_status", "unknown")),
            iterations=int(stats.get("iter_count", 0)),
            solve_time=elapsed,
            stats=stats,
        )


def constraint_violation(nlp: NLP, w: np.ndarray, g: np.ndarray) -> float:
    """max(lbg - g, g - ubg, lbw - w, w - ubw, 0): the largest bound or constraint violation."""
    if not np.all(np.isfinite(w)):
        return float("inf")
    parts = [np.zeros(1), nlp.lbg - g, g - nlp.ubg, nlp.lbw - w, w - nlp.ubw]
    return float(np.max(np.concatenate([np.nan_to_num(p, nan=0.0, neginf=0.0) for p in parts])))
