"""Real-time iteration (SQP-RTI): a fixed number of full SQP steps per solve.

At the linearisation point wb with multipliers (lam_x, lam_g), the shifted previous solution
in receding-horizon control, one step solves the QP

    min_dw  1/2 dw' H dw + grad f(wb)' dw
    s.t.    lbg - g(wb) <= J(wb) dw <= ubg - g(wb),   lbw - wb <= dw <= ubw - wb,

with J = dg/dw, and takes w = wb + dw with the QP's multipliers as the new ones (CasADi's
sign convention: grad f + J' lam_g + lam_x = 0 at a KKT point). The Hessian H is

  gauss_newton  the objective's own Hessian, the constraints' curvature dropped (the
                default when f is quadratic in w: then it is constant and positive
                semidefinite for a convex cost; for another f it is clipped as below);
  exact         the Hessian of the Lagrangian f + lam_g' g, made positive definite block
                by block (a stage's variables form a block): H_k = V diag(max(l_i, d)) V'
                for the eigenvalues l_i and vectors V of the block, d = 'min_eig'.

A solve is split as the real-time iteration literature splits it: 'linearize' evaluates
everything above (one compiled Function) before the measured state is known; 'feedback'
writes the initial-state rows (x_0 - x0) / x_scale = 0 of the QP, the only place x0 enters:
their bounds become x0 / x_scale - wb_x0, and solves the QP (CasADi's conic: 'hpipm' with
the stage dimensions of 'layout.stage_layout', or any conic plugin on the whole sparse QP,
'qpoases', 'daqp', 'osqp', ...; or 'condensed', the dense QP in the controls and daqp).

Safeguards: the QP status and the KKT residual at the linearisation point,
max(|grad f + J' lam_g + lam_x|_inf, constraint and bound violation), are tracked. A step
falls back to the converged 'fallback' solver (Ipopt by default, prepared on the same NLP,
warm-started from the linearisation point) when the QP fails or returns non-finite values,
or when the residual has grown at each of the last 'divergence' steps and by a factor of more
than 'growth' over them (a steady residual, that of a moving reference, is no divergence);
its result says so ('fallback').
"""

from __future__ import annotations

import math
import time
from functools import partial
from typing import ClassVar

import casadi as ca
import numpy as np

from .buffered import BufferedFunction
from .codegen import compiled_function
from .condensed import CondensedQP
from .layout import LayoutError, stage_layout
from .nlp import NLP
from .nlpsolver import NLPSolver, row_order
from .solvers import (
    Solver,
    SolveResult,
    check_limits,
    check_option,
    conic_option_types,
    get_solver,
    register_solver,
)
from .sqp import QP_DEFAULTS as SQP_QP_DEFAULTS

#: the QP solvers' quiet defaults: the SQP method's, and for the real-time iteration HPIPM's
#: 'speed_abs' mode (measured: P2 steps 0.28 ms against 0.35 ms in its default mode, the same
#: closed-loop cost; P1 converges to Ipopt's cost to 1e-10) with residual tolerances 1e-6 (at
#: 1e-10 it stops at its iteration limit on P1), and qpOASES quiet
QP_DEFAULTS = {
    **SQP_QP_DEFAULTS,
    "hpipm": {"hpipm": {"mode": "speed_abs", **{f"res_{r}_max": 1e-6 for r in "gbdm"}}},
    "qpoases": {"printLevel": "none"},
}
HESSIANS = ("auto", "gauss_newton", "exact")


@register_solver("rti")
class RTI(Solver):
    """Real-time iteration: 'iterations' SQP steps (default 1) per solve, each one QP.

    Options: 'iterations', 'hessian' ('auto', 'gauss_newton' or 'exact'), 'qp' (a CasADi
    conic plugin, default 'hpipm', or 'condensed': 'condensed.CondensedQP' and daqp) with
    'qp_options', 'min_eig' (the eigenvalue floor of the
    exact Hessian, default 1e-6), 'fallback' (a solver spec, default 'ipopt'; '' for none),
    'divergence' (consecutive steps of a growing KKT residual that trigger the fallback,
    default 3), 'growth' (the factor the residual must grow by over them, default 10) and
    'fallback_max_time' (seconds a fallback solve may take; MPC's default deadline sets it).
    """

    plugin = "rti"
    OPTIONS: ClassVar[dict[str, str]] = {
        "iterations": "int",
        "hessian": "str:" + "|".join(HESSIANS),
        "qp": "str",
        "qp_options": "dict",
        "min_eig": "float",
        "fallback": "str",
        "divergence": "int",
        "growth": "float",
        "fallback_max_time": "float",
    }

    @classmethod
    def casadi_option_types(cls) -> dict[str, str]:
        return dict(cls.OPTIONS)

    def check_casadi_option(self, key: str, value):
        if key == "iterations" and value < 1:
            raise ValueError(f"rti option 'iterations' must be at least 1, got {value}")
        if key == "divergence" and value < 1:
            raise ValueError(f"rti option 'divergence' must be at least 1, got {value}")
        if key == "min_eig" and not 0 < value < math.inf:
            raise ValueError(f"rti option 'min_eig' must be positive and finite, got {value}")
        if key == "fallback_max_time" and not 0 < value < math.inf:
            raise ValueError(f"rti option 'fallback_max_time' must be positive, got {value}")
        if key == "growth" and not value > 1:
            raise ValueError(f"rti option 'growth' must be more than 1, got {value}")
        if key == "qp" and value != "condensed" and not ca.has_conic(value):
            raise ValueError(f"rti option 'qp': no QP solver {value!r} in CasADi")
        qp = self.options.get("qp", "hpipm")
        if key == "qp_options" and qp == "hpipm":
            if {"N", "nx", "nu", "ng"} & set(value):
                raise ValueError("the hpipm stage structure is set from the transcription")
        if key == "qp_options" and qp != "condensed":
            types = conic_option_types(qp)
            for name, v in value.items():
                check_option(name, v, types, f"the QP solver {qp}")
        if key == "fallback" and value:
            fb = get_solver(value)
            if isinstance(fb, RTI):
                raise ValueError("rti option 'fallback' must be a converged solver, not rti")
        return value

    @property
    def qp(self) -> str:
        return self.options.get("qp", "hpipm")

    def limit_options(self, max_iter: int | None, max_time: float | None) -> dict:
        """max_iter caps (sets) the SQP steps of a solve; there is no wall-time limit."""
        check_limits(max_iter, max_time)
        if max_time is not None:
            raise ValueError("the rti solver has no wall-time limit (max_time)")
        if max_iter is not None and max_iter < 1:
            raise ValueError(f"max_iter must be at least 1 for rti, got {max_iter}")
        return {} if max_iter is None else {"iterations": int(max_iter)}

    def outcome(self, stats: dict) -> tuple[str, str]:
        status = str(stats.get("return_status", ""))
        return ("success" if stats.get("success") else "error"), status

    @classmethod
    def prepared_class(cls) -> type[RTISolver]:
        return RTISolver

    def unstructured(self) -> RTI:
        """On a QP without the stage structure HPIPM takes: the condensed QP."""
        return self if self.options.get("qp", "hpipm") != "hpipm" else self.replace(qp="condensed")

    def with_deadline(self, seconds: float) -> RTI:
        """The converged fallback capped at 'seconds' (unless the options set a cap)."""
        if not self.options.get("fallback", "ipopt") or "fallback_max_time" in self.options:
            return self
        return self.replace(fallback_max_time=float(seconds))


def _is_quadratic(f: ca.SX, w: ca.SX) -> bool:
    """Whether f is (at most) quadratic in w: its Hessian does not depend on w."""
    return not ca.depends_on(ca.hessian(f, w)[0], w)


def _blocks(nlp: NLP, H: ca.SX) -> list[slice]:
    """The stages' slices of w if the Hessian pattern lies within them, else all of w."""
    block = np.empty(nlp.nw, dtype=int)
    for k, st in enumerate(nlp.stages):
        block[st.w] = k
    rows, cols = (np.asarray(v, dtype=int) for v in H.sparsity().get_triplet())
    if len(nlp.stages) and np.array_equal(block[rows], block[cols]):
        return [st.w for st in nlp.stages]
    return [slice(0, nlp.nw)]


class RTISolver(NLPSolver):
    """'RTI' on one NLP: 'linearize(variant)' then 'feedback(variant)' -> SolveResult, or
    both in 'solve(p, w0, lam_x0, lam_g0, variant)'. The buffers are NLPSolver's."""

    def __init__(
        self,
        solver: RTI,
        nlp: NLP,
        *,
        compiled: bool = False,
        verbose: bool = False,
        variants: dict[str, dict] | None = None,
    ) -> None:
        start = time.perf_counter()
        self.solver, self.nlp = solver, nlp
        variants = {"cold": {}} if variants is None else variants
        opts = {}
        for name, extra in variants.items():
            merged = {**solver.options, **extra}
            solver.split_options(merged)
            opts[name] = merged
        self.iterations = {n: int(o.get("iterations", 1)) for n, o in opts.items()}
        first = next(iter(opts.values()))
        qp = first.get("qp", "hpipm")
        if not isinstance(nlp.w, ca.SX):
            raise LayoutError(
                f"rti linearises SX NLPs with states as variables (multiple shooting, "
                f"collocation); {nlp.method!r} on {nlp.prob.name!r} is MX"
            )
        self.layout = stage_layout(nlp, "rti with hpipm") if qp == "hpipm" else None
        self._perm = row_order(self.layout, nlp.ng)
        self.functions = {}
        self._allocate()
        self._quadratic = _is_quadratic(nlp.f, nlp.w)
        kind = first.get("hessian", "auto")
        if kind == "auto":
            kind = "gauss_newton" if self._quadratic else "exact"
        self.hessian = kind
        self.min_eig = float(first.get("min_eig", 1e-6))
        self._build(qp, first.get("qp_options", {}), compiled, verbose)
        fb = first.get("fallback", "ipopt")
        self.fallback_solver = None
        if fb:
            spec = get_solver(fb)
            cap = first.get("fallback_max_time")
            limits = spec.limit_options(None, cap) if cap and spec.wall_time_limit else {}
            self.fallback_solver = spec.prepare(
                nlp,
                compiled=compiled,
                verbose=verbose,
                variants={"warm": {**spec.warm_variant(), **limits}},
            )
        self.divergence = int(first.get("divergence", 3))
        self.growth = float(first.get("growth", 10.0))
        self.compiled = compiled
        self.library = None
        self._pending: SolveResult | None = None
        self._reset_monitor()
        self._prepare_time = None
        self.build_time = time.perf_counter() - start

    # -- set-up --------------------------------------------------------------------------
    def _build(self, qp: str, qp_options: dict, compiled: bool, verbose: bool) -> None:
        nlp = self.nlp
        w, p = nlp.w, nlp.p
        g = nlp.g if self._perm is None else nlp.g[self._perm.tolist()]
        nw, ng = nlp.nw, nlp.ng
        lam_x, lam_g = ca.SX.sym("lam_x", nw), ca.SX.sym("lam_g", ng)
        lbx, ubx = ca.SX.sym("lbx", nw), ca.SX.sym("ubx", nw)
        lbg, ubg = ca.SX.sym("lbg", ng), ca.SX.sym("ubg", ng)
        grad = ca.gradient(nlp.f, w)
        J = ca.jacobian(g, w)
        if self.hessian == "exact":
            H = ca.hessian(nlp.f + ca.dot(lam_g, g), w)[0]
        else:
            H = ca.hessian(nlp.f, w)[0]
        self._clip = self.hessian == "exact" or not self._quadratic
        if self._clip:  # dense blocks, the eigenvalues clipped after each evaluation
            blocks = _blocks(nlp, H)
            h_out = ca.vertcat(*[ca.vec(ca.densify(H[b, b])) for b in blocks])
            H_sp = ca.diagcat(
                *[ca.Sparsity.dense(b.stop - b.start, b.stop - b.start) for b in blocks]
            )
            self._groups = _size_groups(blocks)
        else:
            h_out, H_sp = H, H.sparsity()
        stat = grad + ca.mtimes(J.T, lam_g) + lam_x
        viol = ca.vertcat(lbg - g, g - ubg, lbx - w, w - ubx)
        kkt = ca.fmax(ca.norm_inf(stat), ca.fmax(ca.mmax(viol), 0))
        lin = ca.Function(
            "rti_linearize",
            [w, p, lam_x, lam_g, lbx, ubx, lbg, ubg],
            [h_out, grad, J, lbg - g, ubg - g, lbx - w, ubx - w, kkt],
            ["x0", "p", "lam_x0", "lam_g0", "lbx", "ubx", "lbg", "ubg"],
            ["qp_h", "qp_g", "qp_a", "qp_lba", "qp_uba", "qp_lbx", "qp_ubx", "kkt"],
        )
        if compiled:
            lin = compiled_function(lin)
        b = self.buffers
        self._dw = np.zeros(nw)
        self._kkt = np.zeros(1)
        self._condensed = None
        if qp == "condensed":
            self._condensed = CondensedQP(nlp, H_sp, J.sparsity())
            sizes = {"h": H_sp.nnz(), "g": nw, "a": J.nnz(), "lba": ng, "uba": ng}
            q = {k: np.zeros(n) for k, n in {**sizes, "lbx": nw, "ubx": nw}.items()}
            self.functions = {"linearize": lin}
        else:
            opts = {**QP_DEFAULTS.get(qp, {}), **qp_options, "error_on_fail": False}
            opts["print_time"] = False
            if verbose:
                opts.pop("printLevel", None)
            if self.layout is not None:
                lay = self.layout
                opts.update(N=lay.N, nx=lay.nx, nu=lay.nu, ng=lay.ng)
            try:
                conic = ca.conic("rti_qp", qp, {"h": H_sp, "a": J.sparsity()}, opts)
            except RuntimeError as err:
                if self.layout is None:
                    raise
                raise LayoutError(
                    f"rti with hpipm cannot take the stage structure of {nlp.method!r} on "
                    f"{nlp.prob.name!r} (qp='condensed' or 'osqp' can): {err}"
                ) from None
            # called from a Function around it: hpipm evaluated through a buffer of its own
            # returns a different (wrong) step than a call (CasADi 3.8.2), the wrapper does not
            args = [ca.MX.sym(n, conic.sparsity_in(i)) for i, n in enumerate(conic.name_in())]
            self.qp = ca.Function(
                "rti_qp", args, conic.call(args), conic.name_in(), conic.name_out()
            )
            self.functions = {"linearize": lin, "qp": self.qp}
            q = {n: np.zeros(self.qp.nnz_in(i)) for i, n in enumerate(self.qp.name_in())}
            qp_arrays = dict(q)
            qp_arrays.update(x=self._dw, lam_a=b["lam_g"], lam_x=b["lam_x"])
            self._qp = BufferedFunction(self.qp, qp_arrays)
        self._qp_in = q
        out = {f"qp_{k}": q[k] for k in ("h", "g", "a", "lba", "uba", "lbx", "ubx")}
        self._lin = BufferedFunction(lin, {**b, **out, "kkt": self._kkt})
        self._h = q["h"]
        objective = ca.Function("rti_objective", [w, p], [nlp.f, g], ["x", "p"], ["f", "g"])
        if compiled:
            objective = compiled_function(objective)
        self._objective = BufferedFunction(objective, b)
        # the initial-state rows: g = w_x0 - x0 / x_scale, the QP's bounds x0 / x_scale - wb
        rows = [s.index for s in nlp.g_slots if s.kind == "x0"]
        x0_slot = next((s.index for s in nlp.w_slots if s.kind == "x" and s.tau == 0.0), None)
        sl = nlp.param_slices.get("x0")
        self._x0_rows = None
        if rows and x0_slot is not None and sl is not None and sl.stop > sl.start:
            rows = np.concatenate(rows)
            if self._perm is not None:
                where = np.empty(ng, dtype=int)
                where[self._perm] = np.arange(ng)
                rows = where[rows]
            self._x0_rows, self._x0_w, self._x0_p = rows, x0_slot, sl
            self._x0_scale = 1.0 / nlp.x_scale

    def _reset_monitor(self) -> None:
        self._history: list[float] = []

    # -- the two phases ------------------------------------------------------------------
    def linearize(self, variant: str = "cold") -> None:
        """The preparation phase: the QP at the point and multipliers in the buffers
        x0, lam_x0, lam_g0 with the parameters p (whose x0 need not be the measured one)."""
        start = time.perf_counter()
        self.settle()
        if variant == "cold":
            self._reset_monitor()
        self._linearize()
        self._prepare_time = time.perf_counter() - start

    def _linearize(self) -> None:
        self._lin.run()
        if self._clip:
            self._regularise()
        if self._condensed is not None:
            self._condensed.prepare(self._qp_in)

    def _regularise(self) -> None:
        """Each block of the Hessian (in the QP's buffer) with eigenvalues below min_eig
        raised to it: V diag(max(l, d)) V'."""
        h = self._h
        for start, count, n in self._groups:
            B = h[start : start + count * n * n].reshape(count, n, n)
            lam, V = np.linalg.eigh(B)
            np.maximum(lam, self.min_eig, out=lam)
            B[:] = np.einsum("kij,kj,klj->kil", V, lam, V)

    def feedback(self, variant: str = "cold") -> SolveResult:
        """The feedback phase: the measured x0 (in p) into the initial-state rows, the QP,
        the step; the remaining iterations of 'variant'; the fallback if needed."""
        start = time.perf_counter()
        prepare_time = self._prepare_time
        if prepare_time is None:
            raise RuntimeError("feedback() needs linearize() first")
        self._prepare_time = None
        b, q = self.buffers, self._qp_in
        kkt0 = float(self._kkt[0])
        ok, status = self._qp_step(b, q)
        feedback_time = time.perf_counter() - start
        done = 1
        while ok and done < self.iterations[variant]:
            b["x0"][:], b["lam_x0"][:], b["lam_g0"][:] = b["x"], b["lam_x"], b["lam_g"]
            self._linearize()
            ok, status = self._qp_step(b, q)
            done += 1
        diverging = self._diverging(kkt0)
        fallback = (not ok or diverging) and self.fallback_solver is not None
        stats = {"iter_count": done, "kkt": kkt0, "success": ok, "return_status": status}
        if fallback:
            why = "diverging" if ok else f"QP status {status}"
            ok, status, done = self._fallback(b)
            stats.update(return_status=f"fallback ({why}): {status}", success=ok)
            self._reset_monitor()
        self._objective.run()  # f and g at the new point, in the buffers as nlpsol leaves them
        total = time.perf_counter() - start + prepare_time
        stats["t_wall_total"] = total
        res = SolveResult(ok, total, partial(self._fields, stats))
        res.fallback = fallback
        res.timings = {"prepare_time": prepare_time, "feedback_time": feedback_time}
        self._pending = res
        return res

    def _diverging(self, kkt: float) -> bool:
        """Whether the residual grew at each of the last 'divergence' steps, by more than
        'growth' in all (a non-finite residual diverges at once)."""
        if not np.isfinite(kkt):
            return True
        h = self._history
        h.append(kkt)
        if len(h) > self.divergence + 1:
            del h[0]
        return (
            len(h) == self.divergence + 1
            and all(a < b for a, b in zip(h, h[1:], strict=False))
            and h[-1] > self.growth * h[0]
        )

    def _qp_step(self, b: dict, q: dict) -> tuple[bool, str]:
        if self._x0_rows is not None:
            v = b["p"][self._x0_p] * self._x0_scale - b["x0"][self._x0_w]
            q["lba"][self._x0_rows] = v
            q["uba"][self._x0_rows] = v
        if self._condensed is not None:
            ok = self._condensed.solve(q, self._dw, b["lam_x"], b["lam_g"])
            status = "daqp success" if ok else "daqp failed"
        else:
            self._qp.run()
            st = self._qp.stats()
            ok = bool(st.get("success", False))
            status = str(st.get("return_status", ""))
        ok = ok and bool(np.isfinite(self._dw.sum()))
        np.add(b["x0"], self._dw, out=b["x"])
        return ok, status

    def _fallback(self, b: dict) -> tuple[bool, str, int]:
        """The converged solver from the linearisation point (the measured x0 in its slot)."""
        s = self.fallback_solver
        w0 = b["x0"].copy()
        if self._x0_rows is not None:
            w0[self._x0_w] = b["p"][self._x0_p] * self._x0_scale
        res = s.solve(b["p"], w0, b["lam_x0"], self.from_solver(b["lam_g0"]), "warm")
        if res.success:
            b["x"][:], b["lam_x"][:] = res.w, res.lam_x
            b["lam_g"][:] = self.to_solver(res.lam_g)
        return res.success, res.status, res.iterations

    def _fields(self, stats: dict) -> dict:
        b = self.buffers
        finite = bool(np.isfinite(b["x"]).all())
        outcome, status = self.solver.outcome(stats)
        return {
            "w": b["x"].copy() if finite else np.full(b["x"].size, np.nan),
            "f": float(b["f"][0]) if finite else np.nan,
            "p": b["p"].copy(),
            "g": self.from_solver(b["g"]),
            "lam_x": b["lam_x"].copy(),
            "lam_g": self.from_solver(b["lam_g"]),
            "outcome": outcome,
            "status": status,
            "message": status,
            "iterations": int(stats["iter_count"]),
            "stats": stats,
        }

    def solve(
        self,
        p: np.ndarray,
        w0: np.ndarray,
        lam_x0: np.ndarray | None = None,
        lam_g0: np.ndarray | None = None,
        variant: str = "cold",
    ) -> SolveResult:
        """Both phases from 'w0' (and multipliers, zero if None) with parameters 'p'."""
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
            b["lam_g0"][:] = self.to_solver(lam_g0)
        self.linearize(variant)
        return self.feedback(variant)

    def function(self, variant: str = "cold") -> ca.Function:
        raise NotImplementedError("rti has no single CasADi nlpsol to export")


def _size_groups(blocks: list[slice]) -> list[tuple[int, int, int]]:
    """(offset in the stacked blocks, number of blocks, size) for runs of equal-size blocks."""
    groups, offset = [], 0
    for b in blocks:
        n = b.stop - b.start
        if groups and groups[-1][2] == n:
            groups[-1][1] += 1
        else:
            groups.append([offset, 1, n])
        offset += n * n
    return [tuple(g) for g in groups]
