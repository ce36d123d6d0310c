"""Linear MPC: one condensed QP, solved by a dense dual active-set method (daqp) every step.

The discrete-time model x_{k+1} = A x_k + B u_k + d and the cost

    J = sum_{k=0}^{N-1} [e_k' Q e_k + 2 e_k' S v_k + v_k' R v_k] + e_N' P e_N,
    e_k = x_k - x_ref,  v_k = u_k - u_ref,

with P from the discrete algebraic Riccati equation by default, subject to

    u_lb <= u_k <= u_ub (k = 0..N-1),   x_lb <= x_k <= x_ub (k = 1..N),
    c_lb <= C x_k + D u_k <= c_ub (k = 0..N-1, mixed constraints, optional).

Condensing: with U = [u_0; ...; u_{N-1}] the states are X = [x_0; ...; x_N] = Phi x_0 + Gam U + W
(Phi = [I; A; ...; A^N], Gam[k, j] = A^(k-1-j) B for j < k, W the accumulated offsets d), so

    J(U) = 1/2 U' H U + (F x_0 + c)' U + const,  H = 2 (Gam' Qb Gam + Gam' Sb + Sb' Gam + Rb),

with Qb = blkdiag(Q, ..., Q, P), Rb = blkdiag(R, ...) and Sb the cross weights. H and the
constraint matrix are built once; a step only computes one matrix-vector product M x_0 for the
linear term and the bounds of the state and mixed rows, and calls the solver, which keeps its
workspace and its last active set (the warm start) between steps.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
from scipy.linalg import expm, solve_discrete_are

from nmpc.ocp.problem import OCP, CompiledOCP
from nmpc.ocp.validate import bounds, finite_vector, flag, integer, positive, vector

from .controller import Controller, StepInfo


def _numeric(value, what: str) -> np.ndarray:
    """'value' as a float array (at least 2-D), or a TypeError naming 'what'."""
    try:
        return np.atleast_2d(np.asarray(value, dtype=float))
    except (TypeError, ValueError) as err:
        raise TypeError(f"{what} must be a numeric matrix, got {type(value).__name__}") from err


def _matrix(value, shape: tuple[int, int], what: str) -> np.ndarray:
    """A finite float matrix of the given shape, or a ValueError naming 'what'."""
    a = _numeric(value, what)
    if a.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} must be finite")
    return a


def _vector(value, n: int, default: float, what: str, finite: bool = False) -> np.ndarray:
    """A float vector of n entries (a scalar is broadcast); NaN is refused, inf unless
    'finite' is False."""
    if value is None:
        return np.full(n, default)
    return vector(value, what, n, finite=finite, broadcast=True)


def _psd(M: np.ndarray, what: str, strict: bool = False) -> None:
    if not np.allclose(M, M.T, rtol=1e-10, atol=1e-12):
        raise ValueError(f"{what} must be symmetric")
    low = float(np.min(np.linalg.eigvalsh(0.5 * (M + M.T))))
    if low < (1e-12 if strict else -1e-10) * max(1.0, float(np.max(np.abs(M)))):
        raise ValueError(f"{what} must be positive {'definite' if strict else 'semi-definite'}")


class LinearMPC(Controller):
    """Linear MPC of x_{k+1} = A x_k + B u_k + d by a condensed QP (see the module docstring).

    Parameters
    ----------
    A, B : (nx, nx), (nx, nu) discrete-time matrices.
    Q, R : stage weights; R must be positive definite. ``S``: cross weight (nx, nu).
    N : horizon in steps.
    P : terminal weight (default: the DARE solution of (A, B, Q, R, S)).
    u_lb, u_ub, x_lb, x_ub : bounds (scalars broadcast; inf for none).
    x_ref, u_ref : the set-point (default 0).
    C, D, c_lb, c_ub : mixed constraints c_lb <= C x_k + D u_k <= c_ub.
    d : constant offset of the model.
    dt : the control period in seconds (for the closed loop).
    soft : state and mixed rows as soft constraints (the solver may violate them when the
        measured state makes the hard problem infeasible).
    """

    def __init__(
        self,
        A,
        B,
        Q,
        R,
        N: int,
        *,
        P=None,
        S=None,
        u_lb=None,
        u_ub=None,
        x_lb=None,
        x_ub=None,
        x_ref=None,
        u_ref=None,
        C=None,
        D=None,
        c_lb=None,
        c_ub=None,
        d=None,
        dt: float = 1.0,
        soft: bool = False,
    ) -> None:
        A = _numeric(A, "A")
        nx = A.shape[0]
        A = _matrix(A, (nx, nx), "A")
        Bm = _numeric(B, "B")
        nu = 1 if np.ndim(B) < 2 else Bm.shape[1]
        B = _matrix(Bm.reshape(nx, nu) if Bm.size == nx * nu else Bm, (nx, nu), "B")
        Q, R = _matrix(Q, (nx, nx), "Q"), _matrix(R, (nu, nu), "R")
        S = np.zeros((nx, nu)) if S is None else _matrix(S, (nx, nu), "S")
        _psd(Q, "Q")
        _psd(R, "R", strict=True)
        N = integer(N, "N", minimum=1)
        dt = positive(dt, "dt")
        soft = flag(soft, "soft")
        if P is None:
            try:
                P = solve_discrete_are(A, B, Q, R, s=S)
            except (ValueError, np.linalg.LinAlgError) as err:
                raise ValueError(
                    f"no DARE solution for the terminal weight P ({err}); pass P explicitly"
                ) from err
        P = _matrix(P, (nx, nx), "P")
        _psd(P, "P")
        self.A, self.B, self.Q, self.R, self.S, self.P = A, B, Q, R, S, P
        self.N, self.nx, self.nu, self.dt = int(N), nx, nu, float(dt)
        self.u_lb, self.u_ub = bounds(u_lb, u_ub, "u", nu)
        self.x_lb, self.x_ub = bounds(x_lb, x_ub, "x", nx)
        self.d = _vector(d, nx, 0.0, "d", finite=True)
        if C is None and D is None:
            C, D = np.zeros((0, nx)), np.zeros((0, nu))
        nc = _numeric(C if C is not None else D, "C" if C is not None else "D").shape[0]
        self.C = np.zeros((nc, nx)) if C is None else _matrix(C, (nc, nx), "C")
        self.D = np.zeros((nc, nu)) if D is None else _matrix(D, (nc, nu), "D")
        self.c_lb, self.c_ub = bounds(c_lb, c_ub, "c", nc)
        self.soft = bool(soft)
        self._condense()
        self.set_reference(x_ref, u_ref)
        self.reset()

    # -- set-up ---------------------------------------------------------------------------------
    def _condense(self) -> None:
        """Build Phi, Gam, W, the Hessian H and the constraint rows (once)."""
        A, B, N, nx, nu = self.A, self.B, self.N, self.nx, self.nu
        powers = [np.eye(nx)]
        for _ in range(N):
            powers.append(A @ powers[-1])
        Phi = np.vstack(powers)  # (N+1) nx x nx
        Gam = np.zeros(((N + 1) * nx, N * nu))
        W = np.zeros((N + 1) * nx)
        for k in range(1, N + 1):
            for j in range(k):
                Gam[k * nx : (k + 1) * nx, j * nu : (j + 1) * nu] = powers[k - 1 - j] @ B
            W[k * nx : (k + 1) * nx] = A @ W[(k - 1) * nx : k * nx] + self.d
        Qb = np.kron(np.eye(N + 1), self.Q)
        Qb[N * nx :, N * nx :] = self.P
        Rb = np.kron(np.eye(N), self.R)
        Sb = np.zeros(((N + 1) * nx, N * nu))
        Sb[: N * nx] = np.kron(np.eye(N), self.S)
        H = 2 * (Gam.T @ Qb @ Gam + Gam.T @ Sb + Sb.T @ Gam + Rb)
        self._H = 0.5 * (H + H.T)
        self._Phi, self._Gam, self._W, self._Qb, self._Sb, self._Rb = Phi, Gam, W, Qb, Sb, Rb
        # general rows: state bounds on x_1..x_N, mixed rows C x_k + D u_k on k = 0..N-1
        rows_x = np.flatnonzero(np.isfinite(self.x_lb) | np.isfinite(self.x_ub))
        Mx_U, Mx_x, Mx_w, lb, ub = [], [], [], [], []
        for k in range(1, N + 1):
            sel = k * nx + rows_x
            Mx_U.append(Gam[sel])
            Mx_x.append(Phi[sel])
            Mx_w.append(W[sel])
            lb.append(self.x_lb[rows_x])
            ub.append(self.x_ub[rows_x])
        for k in range(N):
            if not self.C.shape[0]:
                break
            E = np.zeros((self.C.shape[0], N * nu))
            E[:, k * nu : (k + 1) * nu] = self.D
            Mx_U.append(self.C @ Gam[k * nx : (k + 1) * nx] + E)
            Mx_x.append(self.C @ Phi[k * nx : (k + 1) * nx])
            Mx_w.append(self.C @ W[k * nx : (k + 1) * nx])
            lb.append(self.c_lb)
            ub.append(self.c_ub)
        cat = lambda xs, n: np.concatenate(xs) if xs else np.zeros((0, n))  # noqa: E731
        self._Arows = cat(Mx_U, N * nu) if Mx_U else np.zeros((0, N * nu))
        self._Mx = cat(Mx_x, nx) if Mx_x else np.zeros((0, nx))
        w = np.concatenate(Mx_w) if Mx_w else np.zeros(0)
        self._rows_lb = (np.concatenate(lb) if lb else np.zeros(0)) - w
        self._rows_ub = (np.concatenate(ub) if ub else np.zeros(0)) - w
        nU = N * nu
        self._nU = nU
        self._bu = np.concatenate([np.tile(self.u_ub, N), self._rows_ub])
        self._bl = np.concatenate([np.tile(self.u_lb, N), self._rows_lb])
        self._sense = np.zeros(self._bu.size, dtype=np.int32)
        if self.soft:
            self._sense[nU:] = 8

    def set_reference(self, x_ref=None, u_ref=None) -> None:
        """Track the set-point (x_ref, u_ref): rebuilds only the linear term of the cost,

        c = 2 [Gam' Qb (W - Xr) + Sb' (W - Xr) - Gam' Sb Ur - Rb Ur] and F = 2 (Gam' Qb + Sb') Phi.
        """
        N, nx = self.N, self.nx
        self.x_ref = _vector(x_ref, nx, 0.0, "x_ref", finite=True)
        self.u_ref = _vector(u_ref, self.nu, 0.0, "u_ref", finite=True)
        Xr, Ur = np.tile(self.x_ref, N + 1), np.tile(self.u_ref, N)
        Gam, Qb, Sb, Rb = self._Gam, self._Qb, self._Sb, self._Rb
        dev = self._W - Xr
        self._c = 2 * (Gam.T @ Qb @ dev + Sb.T @ dev - Gam.T @ Sb @ Ur - Rb @ Ur)
        F = 2 * (Gam.T @ Qb + Sb.T) @ self._Phi
        # one product per step: M x0 = [F x0; Mx x0]
        self._M = np.vstack([F, self._Mx])
        self._model = None

    def reset(self) -> None:
        """Forget the solver's workspace (its active set) and the last plan."""
        self._model = None
        self._U = None
        self._x0 = None
        self.last = StepInfo()

    # -- the step -------------------------------------------------------------------------------
    def qp(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """(H, f, A_rows, upper, lower) of the QP at measured state x, bounds stacked as the
        solver takes them: the N nu simple bounds on U first, then the general rows."""
        v = self._M @ x
        nU = self._nU
        bu = np.concatenate([self._bu[:nU], self._rows_ub - v[nU:]])
        bl = np.concatenate([self._bl[:nU], self._rows_lb - v[nU:]])
        return self._H, self._c + v[:nU], self._Arows, bu, bl

    def _repr_rows(self) -> list[tuple[str, str]]:
        rows = int(np.isfinite(self._bu).sum() + np.isfinite(self._bl).sum())
        return [
            ("horizon", f"N = {self.N} steps, T = {self.N * self.dt:.4g} s"),
            ("QP", f"{self._nU} variables, {rows} finite bounds (condensed, DAQP)"),
            ("state rows", "soft" if self.soft else "hard"),
        ]

    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        """u_0 of the QP at the measured state x (the time is not used: the model is LTI)."""
        x = finite_vector(x, "measured state", self.nx)
        start = time.perf_counter()
        v = self._M @ x
        nU = self._nU
        f = self._c + v[:nU]
        bu, bl = self._bu, self._bl
        np.subtract(self._rows_ub, v[nU:], out=bu[nU:])
        np.subtract(self._rows_lb, v[nU:], out=bl[nU:])
        if self._model is None:
            import daqp

            self._model = daqp.Model()
            self._model.setup(self._H, f, self._Arows, bu, bl, self._sense)
            self._model.settings = {"eps_prox": 0.0, "primal_tol": 1e-9}
        else:
            self._model.update(f=f, bupper=bu, blower=bl)
        U, fval, flag, info = self._model.solve()
        ok = flag > 0
        if ok:
            self._U, self._x0 = U, x
            u = U[: self.nu]
        elif self._U is not None:  # the previous plan's next control
            self._U = np.r_[self._U[self.nu :], self._U[-self.nu :]]
            u = self._U[: self.nu]
        else:
            u = np.clip(self.u_ref, self.u_lb, self.u_ub)
        self.last = StepInfo(
            success=ok,
            fallback=not ok,
            status=_STATUS.get(flag, str(flag)),
            iterations=int(info["iterations"]),
            solve_time=time.perf_counter() - start,
            cost=float(fval),
        )
        return u

    @property
    def plan(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The last accepted plan: predicted states (N+1, nx) and controls (N, nu)."""
        if self._U is None:
            return None
        X = self._Phi @ self._x0 + self._Gam @ self._U + self._W
        return X.reshape(self.N + 1, self.nx), self._U.reshape(self.N, self.nu)

    # -- from an OCP ----------------------------------------------------------------------------
    @classmethod
    def from_ocp(
        cls,
        ocp: OCP | CompiledOCP,
        dt: float,
        N: int | None = None,
        params: dict | None = None,
        soft: bool | None = None,
    ) -> LinearMPC:
        """The linear MPC of an OCP whose dynamics are affine and whose costs are quadratic.

        Detected symbolically: f(x, u) = Ac x + Bc u + c exactly (Jacobians constant, no time,
        no references), L and the stage cost l quadratic forms about a common set-point
        (x_ref, u_ref) that is an equilibrium of f, E quadratic about x_ref, path constraints
        affine in (x, u). The dynamics and the running cost are discretised exactly for a
        control held over dt (matrix exponentials, Van Loan's method for the cost); the stage
        cost is added at the nodes. N defaults to the OCP's horizon / dt. Raises ValueError
        naming the first part of the OCP that is not linear-quadratic.
        """
        dt = positive(dt, "dt")
        pr = ocp.compile() if isinstance(ocp, OCP) else ocp
        if pr.free_final_time:
            raise ValueError(
                "LinearMPC.from_ocp needs a fixed horizon; the OCP has a free final time"
            )
        if pr.nr:
            raise ValueError(
                "LinearMPC.from_ocp: the OCP has time-varying references; use "
                "set_reference for a set-point"
            )
        if pr.e.numel_out(0):
            raise ValueError(
                "LinearMPC.from_ocp: endpoint constraints are not supported (use a terminal cost)"
            )
        if N is None:
            N = int(round(float(pr.time) / dt))
            if abs(N * dt - float(pr.time)) > 1e-9 * max(1.0, float(pr.time)):
                raise ValueError(f"the horizon {pr.time} s is not a whole number of dt = {dt}")
        lq = _linear_quadratic(pr, params)
        Ad, Bd, cd, Qd, Rd, Sd = _sampled(lq, dt)
        Q, R, S = Qd + lq["Ql"], Rd + lq["Rl"], Sd + lq["Sl"]
        P = lq["P"] if np.any(lq["P"]) else None
        soft_rows = bool(lq["soft"]) if soft is None else soft
        return cls(
            Ad,
            Bd,
            Q,
            R,
            N,
            P=P,
            S=S,
            u_lb=pr.u_lb,
            u_ub=pr.u_ub,
            x_lb=pr.x_lb,
            x_ub=pr.x_ub,
            x_ref=lq["x_ref"],
            u_ref=lq["u_ref"],
            C=lq["C"],
            D=lq["D"],
            c_lb=lq["c_lb"],
            c_ub=lq["c_ub"],
            d=cd,
            dt=dt,
            soft=soft_rows,
        )


_STATUS = {
    1: "optimal",
    2: "soft_optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iter_limit",
    -5: "nonconvex",
    -6: "overdetermined_initial",
}


def _constant(expr: ca.SX, syms: ca.SX) -> bool:
    return not ca.depends_on(expr, syms)


def _linear_quadratic(pr: CompiledOCP, params: dict | None) -> dict:
    """The matrices of an affine-dynamics, quadratic-cost compiled OCP, or a ValueError."""
    x, u, t = ca.SX.sym("x", pr.nx), ca.SX.sym("u", pr.nu), ca.SX.sym("t")
    p = pr.parameter_vector(params)
    r = ca.DM.zeros(pr.nr)
    z = ca.vertcat(x, u)
    f = pr.f(x, u, p, t, r)
    if ca.depends_on(f, t):
        raise ValueError("LinearMPC.from_ocp: the dynamics depend on time")
    J = ca.jacobian(f, z)
    if not _constant(J, z):
        raise ValueError("LinearMPC.from_ocp: the dynamics are not affine in (x, u)")
    zero = ca.DM.zeros(z.shape[0])
    num = ca.Function("lin", [z], [J, ca.substitute(f, z, zero)])
    Jn, c = (np.array(v) for v in num(zero))

    def quadratic(expr: ca.SX, what: str, args: ca.SX) -> tuple[np.ndarray, np.ndarray]:
        if ca.depends_on(expr, t):
            raise ValueError(f"LinearMPC.from_ocp: the {what} depends on time")
        Hs, g = ca.hessian(expr, args)
        if not _constant(Hs, args):
            raise ValueError(f"LinearMPC.from_ocp: the {what} is not quadratic")
        fn = ca.Function("q", [args], [Hs, ca.substitute(g, args, ca.DM.zeros(args.shape[0]))])
        Hn, gn = (np.array(v) for v in fn(ca.DM.zeros(args.shape[0])))
        return 0.5 * Hn, gn.ravel()  # expr = z' W z + g' z + const with W = H / 2

    WL, gL = quadratic(pr.L(x, u, p, t, r), "running cost", z)
    Wl, gl = quadratic(pr.l(x, u, p, t, r), "stage cost", z)
    WE, gE = quadratic(pr.E(x, p, float(pr.time), r), "terminal cost", x)
    W, g = WL + Wl, gL + gl
    # a common set-point z_r with g = -2 W z_r (the costs are quadratic forms about it)
    if np.any(W):
        z_r = np.linalg.lstsq(W, -0.5 * g, rcond=None)[0]
    else:
        z_r = np.zeros(z.shape[0])
    if not np.allclose(W @ z_r, -0.5 * g, atol=1e-9 * max(1.0, np.abs(g).max(initial=0.0))):
        raise ValueError(
            "LinearMPC.from_ocp: the cost's linear terms are not those of a "
            "quadratic form (z - z_ref)' W (z - z_ref)"
        )
    x_ref, u_ref = z_r[: pr.nx], z_r[pr.nx :]
    if np.any(WE) and not np.allclose(2 * WE @ x_ref, -gE, atol=1e-9 * max(1.0, abs(gE).max())):
        raise ValueError(
            "LinearMPC.from_ocp: the terminal cost is not a quadratic form about "
            "the running cost's set-point"
        )
    Ac, Bc = Jn[:, : pr.nx], Jn[:, pr.nx :]
    c = c.ravel()
    if np.any(W) and not np.allclose(Ac @ x_ref + Bc @ u_ref + c, 0.0, atol=1e-9):
        raise ValueError(
            "LinearMPC.from_ocp: the cost's set-point (x_ref, u_ref) is not an "
            "equilibrium of the dynamics"
        )
    Ch, Dh, lo, hi, soft = [], [], [], [], False
    if pr.h.numel_out(0):
        h = pr.h(x, u, p, t, r)
        for j in range(h.shape[0]):
            hj = h[j]
            if ca.depends_on(hj, t) or not _constant(ca.jacobian(hj, z), z):
                raise ValueError(
                    f"LinearMPC.from_ocp: path constraint row {j} is not affine in (x, u)"
                )
            fn = ca.Function("a", [z], [ca.jacobian(hj, z), ca.substitute(hj, z, zero)])
            a, b = (np.array(v).ravel() for v in fn(zero))
            Ch.append(a[: pr.nx])
            Dh.append(a[pr.nx :])
            lo.append(pr.h_lb[j] - b[0])
            hi.append(pr.h_ub[j] - b[0])
        soft = bool(np.any(pr.h_soft))
    nc = len(Ch)
    return {
        "A": Ac,
        "B": Bc,
        "c": c,
        "WL": WL,
        "x_ref": x_ref,
        "u_ref": u_ref,
        "Ql": Wl[: pr.nx, : pr.nx],
        "Rl": Wl[pr.nx :, pr.nx :],
        "Sl": Wl[: pr.nx, pr.nx :],
        "P": WE,
        "C": np.array(Ch).reshape(nc, pr.nx),
        "D": np.array(Dh).reshape(nc, pr.nu),
        "c_lb": np.array(lo),
        "c_ub": np.array(hi),
        "soft": soft,
    }


def _sampled(lq: dict, dt: float) -> tuple[np.ndarray, ...]:
    """Exact zero-order-hold discretisation of x' = A x + B u + c and of the running cost
    integral of z' W z (z = [x - x_ref; u - u_ref]) over one period (Van Loan):

        expm([[-F', W], [0, F]] dt) = [[., G12], [0, G22]],  F = [[A, B], [0, 0]],
        x+ = G22[:nx, :nx] x + G22[:nx, nx:] u + int_0^dt e^(A s) ds c,
        [[Qd, Sd], [Sd', Rd]] = G22' G12.
    """
    A, B, c, W = lq["A"], lq["B"], lq["c"], lq["WL"]
    n, m = B.shape
    F = np.zeros((n + m, n + m))
    F[:n, :n], F[:n, n:] = A, B
    big = np.zeros((2 * (n + m), 2 * (n + m)))
    big[: n + m, : n + m] = -F.T
    big[: n + m, n + m :] = W
    big[n + m :, n + m :] = F
    E = expm(big * dt)
    G22 = E[n + m :, n + m :]
    M = G22.T @ E[: n + m, n + m :]
    M = 0.5 * (M + M.T)
    aug = np.zeros((n + 1, n + 1))  # int_0^dt e^(A s) ds c from the augmented exponential
    aug[:n, :n], aug[:n, n] = A, c
    cd = expm(aug * dt)[:n, n]
    return G22[:n, :n], G22[:n, n:], cd, M[:n, :n], M[n:, n:], M[:n, n:]
