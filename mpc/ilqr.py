"""Iterative LQR (the seed's algorithm) on the OCP's Runge-Kutta discretisation.

Discrete problem: x_{k+1} = F(x_k, u_k), cost sum_k c(x_k, u_k) + E(x_N), where F and the
stage cost c = int L dt + l come from the same integrator as the shooting transcriptions,
so iLQR and multiple shooting solve the same finite-dimensional problem.

Backward pass (Gauss-Newton in the dynamics, exact cost Hessians, regularisation mu):
  Q_x = c_x + A'V_x,  Q_u = c_u + B'V_x,  Q_xx = c_xx + A'V_xx A,
  Q_uu = c_uu + B'V_xx B + mu I,  Q_ux = c_ux + B'V_xx A,
  k = -Q_uu^-1 Q_u,  K = -Q_uu^-1 Q_ux,
  V_x = Q_x + K'Q_uu k + K'Q_u + Q_ux'k,  V_xx = Q_xx + K'Q_uu K + K'Q_ux + Q_ux'K.
Forward pass: u_k <- clip(u_k + alpha k_k + K_k (x_k - xbar_k)) with a line search on alpha
in (0, 1]; control bounds are handled by clamping, and the gains of controls clamped at a
bound are zeroed in the backward pass.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from nmpc.ocp.problem import OCP
from nmpc.transcription.integrators import as_integrator
from nmpc.transcription.nlp import check_state

from .controller import Controller, StepInfo


@dataclass
class ILQRResult:
    x: np.ndarray
    u: np.ndarray
    cost: float
    iterations: int
    converged: bool


class ILQR(Controller):
    """iLQR planner and receding-horizon controller for an OCP with fixed horizon N dt."""

    shifts_by_interval = True

    def __init__(
        self,
        ocp: OCP,
        N: int = 20,
        dt: float = 0.05,
        integrator: str = "rk4",
        substeps: int = 1,
        params: dict | None = None,
        max_iter: int = 100,
        tol: float = 1e-8,
        mu: float = 1e-6,
    ) -> None:
        prob = ocp.compile() if isinstance(ocp, OCP) else ocp
        if prob.free_final_time:
            raise ValueError("iLQR needs a fixed horizon")
        if prob.h.numel_out(0) or prob.e.numel_out(0):
            raise ValueError(
                "iLQR handles control bounds only: the OCP has path or final "
                "constraints (use MPC with an NLP transcription)"
            )
        self.prob, self.N, self.dt = prob, int(N), float(dt)
        self.nx, self.nu = prob.nx, prob.nu
        self.max_iter, self.tol, self.mu0 = max_iter, tol, mu
        self.p = prob.parameter_vector(params)
        rk = as_integrator(integrator, substeps)
        self._fractions = rk.fractions()
        nf = len(self._fractions)
        x, u, t = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu), ca.SX.sym("t")
        R = ca.SX.sym("R", prob.nr, nf)
        index = {round(float(s), 12): j for j, s in enumerate(self._fractions)}

        def rhs(xs, s):
            r = R[:, index[round(float(s), 12)]]
            ts = t + s * self.dt
            return prob.f(xs, u, self.p, ts, r), prob.L(xs, u, self.p, ts, r)

        xn, q, _ = rk.step(rhs, x, self.dt)
        c = q + prob.l(x, u, self.p, t, R[:, 0])
        z = ca.vertcat(x, u)
        # one closed-loop rollout step, u = clip(u_bar + alpha k + K (x - x_bar)), accumulated
        # over the horizon by mapaccum: a rollout is a single CasADi call
        ub, xb, kf = ca.SX.sym("ub", self.nu), ca.SX.sym("xb", self.nx), ca.SX.sym("k", self.nu)
        Kf, alpha = ca.SX.sym("K", self.nu * self.nx), ca.SX.sym("alpha")
        ua = ub + alpha * kf + ca.mtimes(ca.reshape(Kf, self.nu, self.nx), x - xb)
        ua = ca.fmin(ca.fmax(ua, ca.DM(prob.u_lb)), ca.DM(prob.u_ub))
        F = ca.Function("F", [x, u, t, R], [xn, c])
        xa, ca_ = F(x, ua, t, R)
        self._roll = ca.Function("roll", [x, ub, xb, kf, Kf, t, R, alpha], [xa, ua, ca_]).mapaccum(
            "rollout", self.N, [0], [0]
        )
        self._D = ca.Function(
            "D",
            [x, u, t, R],
            [ca.jacobian(xn, x), ca.jacobian(xn, u), ca.gradient(c, z), ca.hessian(c, z)[0]],
        ).map(self.N)
        xT, rT = ca.SX.sym("xT", self.nx), ca.SX.sym("rT", prob.nr)
        E = prob.E(xT, self.p, self.N * self.dt, rT)
        self._E = ca.Function("E", [xT, rT], [E, ca.gradient(E, xT), ca.hessian(E, xT)[0]])
        self._U: np.ndarray | None = None
        self.last = StepInfo()

    def _references(self, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """References at every RK fraction of every step, (nr, N nf) with step k in columns
        k nf .. (k+1) nf - 1, and at the end of the horizon."""
        pr = self.prob
        steps = np.arange(self.N)[:, None] + self._fractions[None, :]
        times = t0 + self.dt * steps.ravel()
        if not pr.nr:
            return np.zeros((0, times.size)), np.zeros(0)
        end = pr.reference_samples(np.array([t0 + self.N * self.dt]))[0]
        return pr.reference_samples(times).T, end

    def _rollout(self, x0, U, t0, R, RT, X=None, K=None, k=None, alpha=1.0):
        """Simulate; with a nominal (X, K, k): u_k = clip(U_k + alpha k_k + K_k (x_k - X_k))."""
        N, nx, nu = self.N, self.nx, self.nu
        if X is None:
            X, K, k = np.zeros((N + 1, nx)), np.zeros((N, nu, nx)), np.zeros((N, nu))
        Kcols = K.transpose(0, 2, 1).reshape(N, nu * nx).T  # column-major per stage
        times = t0 + self.dt * np.arange(N)
        xs, us, cs = self._roll(x0, U.T, X[:-1].T, k.T, Kcols, times[None, :], R, alpha)
        Xn = np.vstack([x0, np.array(xs).T])
        cost = float(np.sum(np.array(cs))) + float(self._E(Xn[-1], RT)[0])
        return Xn, np.array(us).T, cost

    def plan(self, x0, t0: float = 0.0, U0: np.ndarray | None = None) -> ILQRResult:
        """Minimise the discrete cost from x0, starting from the controls U0 (N, nu)."""
        x0 = check_state(x0, self.nx, "initial state")
        pr, nx, nu, N = self.prob, self.nx, self.nu, self.N
        U = np.tile(pr.u_guess, (N, 1)) if U0 is None else np.array(U0, float)
        R, RT = self._references(t0)
        X, U, J = self._rollout(x0, U, t0, R, RT)
        mu = self.mu0
        times = t0 + self.dt * np.arange(N)
        iterations, converged = 0, False
        for iterations in range(1, self.max_iter + 1):  # noqa: B007 - the count is returned
            A, B, g, H = (np.array(v) for v in self._D(X[:-1].T, U.T, times[None, :], R))
            A = A.reshape(nx, N, nx).transpose(1, 0, 2)
            B = B.reshape(nx, N, nu).transpose(1, 0, 2)
            g = g.T
            H = H.reshape(nx + nu, N, nx + nu).transpose(1, 0, 2)
            _, Vx, Vxx = (np.array(v) for v in self._E(X[-1], RT))
            Vx = Vx.ravel()
            K = np.zeros((N, nu, nx))
            kff = np.zeros((N, nu))
            dV = 0.0
            ok = True
            for i in range(N - 1, -1, -1):
                Qx = g[i, :nx] + A[i].T @ Vx
                Qu = g[i, nx:] + B[i].T @ Vx
                Qxx = H[i, :nx, :nx] + A[i].T @ Vxx @ A[i]
                Quu = H[i, nx:, nx:] + B[i].T @ Vxx @ B[i] + mu * np.eye(nu)
                Qux = H[i, nx:, :nx] + B[i].T @ Vxx @ A[i]
                try:
                    L = np.linalg.cholesky(Quu)
                except np.linalg.LinAlgError:
                    ok = False
                    break
                kk = -np.linalg.solve(L.T, np.linalg.solve(L, Qu))
                KK = -np.linalg.solve(L.T, np.linalg.solve(L, Qux))
                # controls at a bound that the step would push further out keep no gain
                at_lb = (U[i] <= pr.u_lb + 1e-12) & (kk < 0)
                at_ub = (U[i] >= pr.u_ub - 1e-12) & (kk > 0)
                clamped = at_lb | at_ub
                kk[clamped] = 0.0
                KK[clamped] = 0.0
                K[i], kff[i] = KK, kk
                Vx = Qx + KK.T @ Quu @ kk + KK.T @ Qu + Qux.T @ kk
                Vxx = Qxx + KK.T @ Quu @ KK + KK.T @ Qux + Qux.T @ KK
                Vxx = 0.5 * (Vxx + Vxx.T)
                dV += float(kk @ Qu + 0.5 * kk @ Quu @ kk)
            if not ok:
                mu = max(10 * mu, 1e-6)
                continue
            accepted = False
            for alpha in 0.5 ** np.arange(10):
                Xn, Un, Jn = self._rollout(x0, U, t0, R, RT, X, K, kff, alpha)
                if Jn < J - 1e-4 * alpha * max(-dV, 0.0) or Jn < J - 1e-12 * abs(J):
                    accepted = True
                    break
            if not accepted:
                mu = max(10 * mu, 1e-6)
                if mu > 1e8:
                    break
                continue
            decrease = J - Jn
            X, U, J = Xn, Un, Jn
            mu = max(mu / 10, self.mu0)
            if decrease < self.tol * max(1.0, abs(J)):
                converged = True
                break
        return ILQRResult(X, U, J, iterations, converged)

    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        """Plan from x (warm-started by the previous plan shifted one step); apply u_0."""
        U0 = None if self._U is None else np.vstack([self._U[1:], self._U[-1:]])
        start = time.perf_counter()
        res = self.plan(x, t, U0)
        self._U = res.u
        self.last = StepInfo(
            success=res.converged,
            status="converged" if res.converged else "max_iter",
            iterations=res.iterations,
            solve_time=time.perf_counter() - start,
            cost=res.cost,
            plan_t=t + self.dt * np.arange(self.N + 1),
            plan_x=res.x,
            plan_u=res.u,
        )
        return res.u[0]

    def reset(self) -> None:
        self._U = None
