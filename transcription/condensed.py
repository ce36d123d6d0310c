"""The RTI QP condensed to a dense QP in the free variables, solved by daqp (small horizons).

The QP's equality rows E that define the states (gap and collocation rows) are solved for
the state steps dD (all states but the initial one), the initial-state rows fix dZ (the
initial state's step, known only in the feedback phase), the rest dU are the QP's variables:

    dD = s + T_U dU + T_Z dZ,   [s, T_U, T_Z] = J_ED^-1 [r_E, -J_EU, -J_EZ],
    dw = m + M_U dU + M_Z dZ,

    min 1/2 dU' (M_U' H M_U) dU + (M_U' (H m + grad f) + M_U' H M_Z dZ)' dU
    s.t. the bounds of dU, and the other rows of J and the bounds of dD as rows in dU.

The preparation builds this dense QP (NumPy); the feedback adds the dZ terms to its linear
term and bounds and calls daqp (a dual active-set method). The multipliers of the eliminated
rows follow from stationarity, H dw + grad f + J' lam_g + lam_x = 0, in the columns of dD
(the rows E) and of dZ (the initial-state rows).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .layout import LayoutError
from .nlp import NLP

_BIG = 1e30  # daqp's infinity


class CondensedQP:
    """The dense condensed QP of one NLP's linearisation, from RTISolver's QP buffers."""

    def __init__(self, nlp: NLP, H_sp: ca.Sparsity, J_sp: ca.Sparsity) -> None:
        eq_kinds = ("gap", "colloc")
        E = [s.index for s in nlp.g_slots if s.kind in eq_kinds]
        X0 = [s.index for s in nlp.g_slots if s.kind == "x0"]
        z = next((s.index for s in nlp.w_slots if s.kind == "x" and s.tau == 0.0), None)
        E = np.concatenate(E) if E else np.zeros(0, int)
        self.x0_rows = np.concatenate(X0) if X0 else np.zeros(0, int)
        self.Z = z if X0 and z is not None else np.zeros(0, int)
        states = [s.index for s in nlp.w_slots if s.kind == "x"]
        D = np.setdiff1d(np.concatenate(states) if states else np.zeros(0, int), self.Z)
        if nlp.T_index is not None or E.size != D.size or not (nlp.lbg[E] == nlp.ubg[E]).all():
            raise LayoutError(
                f"the condensed QP needs one equality row per state to eliminate (multiple "
                f"shooting or collocation, fixed horizon); {nlp.method!r} on "
                f"{nlp.prob.name!r} has {E.size} rows for {D.size} states"
            )
        self.E, self.D = E, D
        self.U = np.setdiff1d(np.arange(nlp.nw), np.concatenate([D, self.Z]))
        self.I = np.setdiff1d(np.arange(nlp.ng), np.concatenate([E, self.x0_rows]))
        self.nw, self.ng = nlp.nw, nlp.ng
        self._h = tuple(np.asarray(v, int) for v in H_sp.get_triplet())
        self._a = tuple(np.asarray(v, int) for v in J_sp.get_triplet())
        self._model = None

    def prepare(self, q: dict) -> None:
        """The dense QP at the linearisation in the QP buffers 'q' (h, g, a, bounds)."""
        nw, D, U, Z, E, I = self.nw, self.D, self.U, self.Z, self.E, self.I
        H = np.zeros((nw, nw))
        H[self._h] = q["h"]
        J = np.zeros((self.ng, nw))
        J[self._a] = q["a"]
        JE = J[E]
        rhs = np.hstack([q["lba"][E][:, None], -JE[:, U], -JE[:, Z]])
        sol = np.linalg.solve(JE[:, D], rhs)
        nU = U.size
        m = np.zeros(nw)
        m[D] = sol[:, 0]
        MU = np.zeros((nw, nU))
        MU[D] = sol[:, 1 : 1 + nU]
        MU[U, np.arange(nU)] = 1.0
        MZ = np.zeros((nw, Z.size))
        MZ[D] = sol[:, 1 + nU :]
        MZ[Z, np.arange(Z.size)] = 1.0
        HMU = H @ MU
        self.Hc = MU.T @ HMU
        self.gc = MU.T @ (H @ m + q["g"])
        self.G = HMU.T @ MZ
        fin = np.isfinite(q["lbx"][D]) | np.isfinite(q["ubx"][D])
        JI = J[I]
        rows = np.vstack([JI @ MU, MU[D][fin]])
        off = np.concatenate([JI @ m, m[D][fin]])
        self.K = np.vstack([JI @ MZ, MZ[D][fin]])
        lo = np.concatenate(
            [q["lbx"][U], q["lba"][I] - off[: I.size], q["lbx"][D][fin] - off[I.size :]]
        )
        hi = np.concatenate(
            [q["ubx"][U], q["uba"][I] - off[: I.size], q["ubx"][D][fin] - off[I.size :]]
        )
        self.lo, self.hi = np.clip(lo, -_BIG, _BIG), np.clip(hi, -_BIG, _BIG)
        self.A, self.m, self.MU, self.MZ, self.H, self.J = rows, m, MU, MZ, H, J
        self.fin = fin
        self.sense = np.zeros(self.lo.size, dtype=np.int32)
        import daqp

        self._model = daqp.Model()
        self._ready = self._setup(self.gc, self.hi.copy(), self.lo.copy())

    def _setup(self, f: np.ndarray, hi: np.ndarray, lo: np.ndarray) -> bool:
        """daqp's set-up on this QP; False where it refuses it (infeasible bounds, a Hessian
        that is not positive definite), and the next solve tries again."""
        return self._model.setup(self.Hc, f, self.A, hi, lo, self.sense)[0] >= 0

    def solve(self, q: dict, dw: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray) -> bool:
        """The feedback: dZ from the initial-state rows' bounds, the QP, the step 'dw' and
        the multipliers (written in place); whether daqp succeeded."""
        dZ = q["lba"][self.x0_rows] if self.Z.size else np.zeros(0)
        nU = self.U.size
        kz = self.K @ dZ
        hi, lo = self.hi.copy(), self.lo.copy()
        hi[nU:] -= kz
        lo[nU:] -= kz
        f = self.gc + self.G @ dZ
        if self._ready:
            self._model.update(f=f, bupper=hi, blower=lo)
        else:
            self._ready = self._setup(f, hi, lo)
        if not self._ready:
            dw[:] = np.nan
            return False
        x, _, flag, info = self._model.solve()
        ok = flag > 0
        if not ok:
            dw[:] = np.nan
            return False
        dw[:] = self.m + self.MU @ x + self.MZ @ dZ
        lam = info["lam"]
        lam_x[:] = 0.0
        lam_g[:] = 0.0
        lam_x[self.U] = lam[:nU]
        lam_g[self.I] = lam[nU : nU + self.I.size]
        lam_x[self.D[self.fin]] = lam[nU + self.I.size :]
        r = self.H @ dw + q["g"] + self.J.T @ lam_g + lam_x  # without the rows E and x0
        lam_g[self.E] = np.linalg.solve(self.J[self.E][:, self.D].T, -r[self.D])
        if self.Z.size:
            r = self.H @ dw + q["g"] + self.J.T @ lam_g + lam_x
            lam_g[self.x0_rows] = -r[self.Z]  # the initial-state rows are the identity on Z
        return True
