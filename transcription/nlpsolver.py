"""A solver built on one NLP, called many times with almost no Python in between.

The CasADi nlpsol is built once per option set ('variants', e.g. a cold and a warm-start
set), from the symbolic NLP or from a compiled library of its functions ('codegen'). Its
inputs and outputs live in NumPy buffers bound to the solver ('buffered.BufferedFunction'),
so the bounds, which do not change, are written once, and a solve copies only what changed.
The solver raises on failure (CasADi's 'error_on_fail'), so a successful solve needs no
statistics: they, the constraint values and the multipliers are read when first asked for.
"""

from __future__ import annotations

import time
from functools import partial
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import scipy.sparse as sp

from .buffered import BufferedFunction
from .interrupt import check as check_interrupt
from .layout import LayoutError
from .nlp import NLP
from .solvers import SolveResult

if TYPE_CHECKING:
    from .solvers import Solver


def row_order(layout, ng: int) -> np.ndarray | None:
    """The solver's order of the constraint rows (a stage layout's permutation), or None
    where it is the NLP's own."""
    perm = None if layout is None else layout.perm
    return None if perm is None or np.array_equal(perm, np.arange(ng)) else perm


class NLPSolver:
    """'solver' on 'nlp': 'solve(p, w0, lam_x0, lam_g0, variant)' -> SolveResult.

    A solve never raises a solver error: it comes back as an unsuccessful result with the
    solver's status and whole message. 'buffers' are the solver's inputs and outputs (g and
    its multipliers in the solver's row order, 'to_solver'); 'build_time' is the time spent
    building (and compiling).
    """

    def __init__(
        self,
        solver: Solver,
        nlp: NLP,
        *,
        compiled: bool = False,
        verbose: bool = False,
        variants: dict[str, dict] | None = None,
    ) -> None:
        start = time.perf_counter()
        self.solver, self.nlp = solver, nlp
        variants = {"cold": {}} if variants is None else variants
        self.layout = solver.layout(nlp)
        self._perm = row_order(self.layout, nlp.ng)
        g = nlp.g if self._perm is None else nlp.g[self._perm.tolist()]
        self.problem = {"x": nlp.w, "f": nlp.f, "g": g, "p": nlp.p}
        options = {
            name: solver.nlpsol_options({**solver.options, **extra}, verbose, self.layout)
            for name, extra in variants.items()
        }
        if nlp.hess_lag is not None:  # MX single shooting: the Hessian built in linear time
            for opts in options.values():
                if not opts.get("expand"):
                    opts["hess_lag"] = nlp.hess_lag
        self.library = None
        if compiled:
            from .codegen import nlp_library

            self.library = nlp_library(solver, self.problem, next(iter(options.values())))
        self.functions: dict[str, ca.Function] = {}
        built: list[tuple[dict, ca.Function]] = []
        for name, opts in options.items():
            same = next((f for o, f in built if o == opts), None)
            if same is None:
                same = self._nlpsol(f"{solver.name}_{name}", opts, built[0][1] if built else None)
                built.append((opts, same))
            self.functions[name] = same
        self._eager = {n: not o.get("error_on_fail", False) for n, o in options.items()}
        self._bind()
        self._pending: SolveResult | None = None
        self._totals: dict[int, dict] = {}
        self.compiled = self.library is not None
        self.build_time = time.perf_counter() - start

    def _nlpsol(self, name: str, opts: dict, first: ca.Function | None) -> ca.Function:
        source = self.problem if self.library is None else self.library
        if first is not None and self.library is None:
            for option, fname in self.solver.shared_functions().items():
                try:
                    opts = {**opts, option: first.get_function(fname)}
                except RuntimeError:  # the first instance has no such function
                    pass
        try:
            return ca.nlpsol(name, self.solver.plugin, source, opts)
        except RuntimeError as err:
            if self.layout is not None:
                raise LayoutError(
                    f"{self.solver.name} cannot take the stage structure of {self.nlp.method!r}"
                    f" on {self.nlp.prob.name!r}: {err}"
                ) from None
            raise

    def _allocate(self) -> None:
        """Allocate the buffers (nlpsol's inputs and outputs), write the constant bounds."""
        nlp = self.nlp
        nw, ng, npar = nlp.nw, nlp.ng, nlp.p.shape[0]
        sizes = {"x0": nw, "p": npar, "lbx": nw, "ubx": nw, "lbg": ng, "ubg": ng}
        sizes.update(lam_x0=nw, lam_g0=ng, x=nw, f=1, g=ng, lam_x=nw, lam_g=ng, lam_p=npar)
        self.buffers = {k: np.zeros(n) for k, n in sizes.items()}
        b = self.buffers
        b["lbx"][:], b["ubx"][:] = nlp.lbw, nlp.ubw
        b["lbg"][:], b["ubg"][:] = self.to_solver(nlp.lbg), self.to_solver(nlp.ubg)

    def _bind(self) -> None:
        """Allocate the buffers and bind them to every instance."""
        self._allocate()
        b = self.buffers
        bound: dict[int, BufferedFunction] = {}
        self._calls = {}
        for name, fn in self.functions.items():
            if id(fn) not in bound:
                bound[id(fn)] = BufferedFunction(fn, b)
            self._calls[name] = bound[id(fn)]

    def to_solver(self, v: np.ndarray) -> np.ndarray:
        """Constraint values or multipliers in the solver's row order."""
        return v if self._perm is None else v[self._perm]

    def from_solver(self, v: np.ndarray) -> np.ndarray:
        """A copy in the NLP's row order."""
        if self._perm is None:
            return v.copy()
        out = np.empty_like(v)
        out[self._perm] = v
        return out

    def settle(self) -> None:
        """Read the last solve's deferred fields now (its buffers are about to change)."""
        if self._pending is not None:
            self._pending.settle()
            self._pending = None

    def set_bounds(self, lbw=None, ubw=None) -> None:
        """Replace the variable bounds of every later solve."""
        if lbw is not None:
            self.buffers["lbx"][:] = lbw
        if ubw is not None:
            self.buffers["ubx"][:] = ubw

    def solve(
        self,
        p: np.ndarray,
        w0: np.ndarray,
        lam_x0: np.ndarray | None = None,
        lam_g0: np.ndarray | None = None,
        variant: str = "cold",
    ) -> SolveResult:
        """Solve from 'w0' (and multipliers, zero if None) with parameters 'p'; an
        argument that is the buffer itself ('buffers', lam_g0 in solver order) is left as
        it is, so a caller that writes the buffers in place copies nothing."""
        self.settle()
        b = self.buffers
        if w0 is not b["x0"]:
            b["x0"][:] = w0
        if p is not b["p"]:
            b["p"][:] = p
        if lam_x0 is not b["lam_x0"]:
            b["lam_x0"][:] = 0.0 if lam_x0 is None else lam_x0
        if lam_g0 is None:
            b["lam_g0"][:] = 0.0
        elif lam_g0 is not b["lam_g0"]:
            b["lam_g0"][:] = lam_g0 if self._perm is None else lam_g0[self._perm]
        call = self._calls[variant]
        start = time.perf_counter()
        try:
            call.run()
            raised = None
        except RuntimeError as err:
            raised = err
        elapsed = time.perf_counter() - start
        check_interrupt()  # Ctrl-C inside the solver, which turned it into a failure
        if raised is None and not self._eager[variant]:
            res = SolveResult(True, elapsed, partial(self._fields, call, None, elapsed))
            self._pending = res
            return res
        fields = self._fields(call, raised, elapsed)
        return SolveResult(fields["outcome"] in ("success", "acceptable"), elapsed, **fields)

    def _fields(self, call: BufferedFunction, raised: Exception | None, elapsed: float) -> dict:
        """The deferred fields of a result, read from the buffers and the statistics (whose
        call counts and times a buffer accumulates: this solve's are the differences;
        t_wall_total is the solver call's wall time)."""
        b = self.buffers
        try:
            stats = self._per_solve(call, call.stats())
            stats["t_wall_total"] = elapsed
            outcome, status = self.solver.outcome(stats)
            failed_status = raised is None or "error_on_fail" in str(raised)
        except RuntimeError as err:  # the solver raised before it recorded anything
            stats, outcome, status, failed_status = {}, "error", "", False
            raised = raised or err
        started = status not in ("", "Unset")  # the solver ran (else: refused its inputs)
        if not failed_status:  # an error, not a status: keep its whole text
            message = str(raised)
            outcome = "error"
            if not started:
                status = "Error: " + (message.strip().splitlines() or [""])[-1]
        else:
            message = status
        finite = failed_status and bool(np.isfinite(b["x"]).all())
        return {
            "w": b["x"].copy() if finite else np.full(b["x"].size, np.nan),
            "f": float(b["f"][0]) if finite else np.nan,
            "p": b["p"].copy(),
            "g": self.from_solver(b["g"]),
            "lam_x": b["lam_x"].copy(),
            "lam_g": self.from_solver(b["lam_g"]),
            "outcome": outcome,
            "status": status,
            "message": message,
            "iterations": int(stats.get("iter_count", 0)) if started else 0,
            "stats": stats,
        }

    def _per_solve(self, call: BufferedFunction, raw: dict) -> dict:
        counters = ("n_call_", "t_wall_", "t_proc_")
        before = self._totals.get(id(call), {})
        self._totals[id(call)] = {k: v for k, v in raw.items() if k.startswith(counters)}
        return {k: v - before.get(k, 0) if k.startswith(counters) else v for k, v in raw.items()}

    def shift_function(self, S_w: sp.spmatrix, S_g: sp.spmatrix, x0_index, x0_from_p):
        """A BufferedFunction that writes the warm start of the next solve from the last
        solution, in the buffers: x0 = S_w x with x0[x0_index] = p[x0_from_p] (the measured
        initial state, scaled), lam_x0 = S_w lam_x, lam_g0 = S_g lam_g (in solver order)."""
        nw, npar = self.nlp.nw, self.nlp.p.shape[0]
        S_w = sp.csr_matrix(S_w)
        keep = np.ones(nw)
        E = sp.lil_matrix((nw, npar))
        if x0_index is not None:
            idx, src, scale = x0_from_p
            keep[idx] = 0.0
            for i, j, s in zip(idx, src, scale, strict=True):
                E[i, j] = s
        S_g = sp.csr_matrix(S_g)
        if self._perm is not None:
            P = sp.csr_matrix((np.ones(self.nlp.ng), (np.arange(self.nlp.ng), self._perm)))
            S_g = P @ S_g @ P.T
        p, w = ca.SX.sym("p", npar), ca.SX.sym("w", nw)
        lx, lg = ca.SX.sym("lam_x", nw), ca.SX.sym("lam_g", self.nlp.ng)
        x0 = _mtimes(sp.diags(keep) @ S_w, w) + _mtimes(E.tocsr(), p)
        fn = ca.Function(
            "warm_start",
            [p, w, lx, lg],
            [x0, _mtimes(S_w, lx), _mtimes(S_g, lg)],
            ["p", "x", "lam_x", "lam_g"],
            ["x0", "lam_x0", "lam_g0"],
        )
        return BufferedFunction(fn, self.buffers)

    def function(self, variant: str = "cold") -> ca.Function:
        """The CasADi nlpsol of 'variant'."""
        return self.functions[variant]


def _mtimes(S: sp.spmatrix, v: ca.SX) -> ca.SX:
    """S v as a dense SX vector, S sparse."""
    S = sp.coo_matrix(S)
    M = ca.DM.triplet(S.row.tolist(), S.col.tolist(), S.data.tolist(), S.shape[0], S.shape[1])
    return ca.densify(ca.mtimes(M, v))
