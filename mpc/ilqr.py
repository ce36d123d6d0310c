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

Both passes are CasADi Functions: one call per iteration evaluates the stage derivatives
(a map over the stages), the backward pass (a mapaccum over the stages in reverse) and the
rollouts for every line-search step (a map over alpha); Python only picks the step.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from nmpc.ocp.problem import OCP
from nmpc.ocp.validate import finite_vector, flag, integer, nonnegative, positive, real
from nmpc.transcription.buffered import BufferedFunction
from nmpc.transcription.codegen import compiled_function
from nmpc.transcription.integrators import as_integrator

from .controller import Controller, StepInfo

#: the line-search steps, tried in this order; all rollouts are one call
ALPHAS = 0.5 ** np.arange(10)


@dataclass
class ILQRResult:
    """States (N+1, nx), controls (N, nu), the cost, iterations and convergence."""

    x: np.ndarray
    u: np.ndarray
    cost: float
    iterations: int
    converged: bool


class ILQR(Controller):
    """iLQR planner and receding-horizon controller for an OCP with fixed horizon N dt.

    The passes run as SX Functions on NumPy buffers; 'compiled' compiles them to C (cached
    on disk like the NLP functions, see transcription.codegen), about 3x faster per iteration.
    """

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
        compiled: bool = False,
    ) -> None:
        N, dt = integer(N, "N", minimum=1), positive(dt, "dt")
        max_iter = integer(max_iter, "max_iter", minimum=1)
        tol, mu = positive(tol, "tol"), nonnegative(mu, "mu")
        compiled = flag(compiled, "compiled")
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
        roll = ca.Function("roll", [x, ub, xb, kf, Kf, t, R, alpha], [xa, ua, ca_]).mapaccum(
            "rollout", self.N, [0], [0]
        )
        D = ca.Function(
            "D",
            [x, u, t, R],
            [ca.jacobian(xn, x), ca.jacobian(xn, u), ca.gradient(c, z), ca.hessian(c, z)[0]],
        ).map(self.N)
        self.derivatives = D  # (X, U, t, R) -> stage Jacobians A, B, cost gradients and Hessians
        xT, rT = ca.SX.sym("xT", self.nx), ca.SX.sym("rT", prob.nr)
        E = prob.E(xT, self.p, self.N * self.dt, rT)
        E_fn = ca.Function("E", [xT, rT], [E, ca.gradient(E, xT), ca.hessian(E, xT)[0]])
        self._terminal = E_fn  # (x_N, r_N) -> E, its gradient and Hessian
        rollout = self._rollout_function(roll, E_fn)
        iterate = self._iteration_function(D, E_fn, rollout)
        # in place on NumPy buffers, as SX (or compiled C) for speed
        build = compiled_function if compiled else (lambda f: f)
        self._rollout = BufferedFunction(build(rollout.expand()))
        self._iterate = BufferedFunction(build(iterate.expand()))
        self._search = BufferedFunction(build(self._search_function(rollout).expand()))
        self._U: np.ndarray | None = None
        self.last = StepInfo()

    # -- the compiled passes ---------------------------------------------------------------
    def _rollout_function(self, roll: ca.Function, E_fn: ca.Function) -> ca.Function:
        """(x0, U, X, k, K, times, R, rT, alpha) -> (X, U, J): one closed-loop rollout and
        its cost sum_k c_k + E(x_N)."""
        N, nx, nu, nr = self.N, self.nx, self.nu, self.prob.nr
        nf = len(self._fractions)
        x0, U, X = ca.MX.sym("x0", nx), ca.MX.sym("U", nu, N), ca.MX.sym("X", nx, N)
        k, K = ca.MX.sym("k", nu, N), ca.MX.sym("K", nu * nx, N)
        times, R = ca.MX.sym("t", 1, N), ca.MX.sym("R", nr, N * nf)
        rT, alpha = ca.MX.sym("rT", nr), ca.MX.sym("alpha")
        xs, us, cs = roll(x0, U, X, k, K, times, R, alpha)
        J = ca.sum2(cs) + E_fn(xs[:, -1], rT)[0]
        return ca.Function(
            "rollout_cost",
            [x0, U, X, k, K, times, R, rT, alpha],
            [ca.horzcat(x0, xs), us, J],
            ["x0", "U", "X", "k", "K", "t", "R", "rT", "alpha"],
            ["X_roll", "U_roll", "J"],
        )

    def _search_function(self, rollout: ca.Function) -> ca.Function:
        """The rollouts of the shorter line-search steps ALPHAS[1:] (a map) with their costs."""
        names = rollout.name_in()
        args = [ca.MX.sym(n, rollout.size_in(i)) for i, n in enumerate(names[:-1])]
        Xa, Ua, Ja = rollout.map(len(ALPHAS) - 1)(*args, ca.DM(ALPHAS[1:]).T)
        return ca.Function("line_search", args, [Xa, Ua, Ja], names[:-1], ["Xa", "Ua", "Ja"])

    def _backward_step(self) -> ca.Function:
        """One stage of the backward pass (the formulas of the module docstring): the value
        (V_x, V_xx), the predicted decrease dV and the smallest leading minor of Q_uu seen so
        far, updated from stage k's derivatives; and the gains vec(K_k), k_k."""
        nx, nu, pr = self.nx, self.nu, self.prob
        Vx, Vxx = ca.SX.sym("Vx", nx), ca.SX.sym("Vxx", nx, nx)
        dV, ok = ca.SX.sym("dV"), ca.SX.sym("ok")
        A, B = ca.SX.sym("A", nx, nx), ca.SX.sym("B", nx, nu)
        g, H = ca.SX.sym("g", nx + nu), ca.SX.sym("H", nx + nu, nx + nu)
        u, mu = ca.SX.sym("u", nu), ca.SX.sym("mu")
        Qx = g[:nx] + A.T @ Vx
        Qu = g[nx:] + B.T @ Vx
        Qxx = H[:nx, :nx] + A.T @ Vxx @ A
        Quu = H[nx:, nx:] + B.T @ Vxx @ B + mu * ca.SX.eye(nu)
        Qux = H[nx:, :nx] + B.T @ Vxx @ A
        minor = ca.mmin(ca.vertcat(*[ca.det(Quu[:i, :i]) for i in range(1, nu + 1)]))
        sol = -ca.solve(Quu, ca.horzcat(Qu, Qux))
        kk, KK = sol[:, 0], sol[:, 1:]
        # controls at a bound that the step would push further out keep no gain
        at_lb = ca.logic_and(u <= ca.DM(pr.u_lb) + 1e-12, kk < 0)
        at_ub = ca.logic_and(u >= ca.DM(pr.u_ub) - 1e-12, kk > 0)
        keep = 1 - ca.logic_or(at_lb, at_ub)
        kk, KK = kk * keep, ca.diag(keep) @ KK
        Vx_new = Qx + KK.T @ Quu @ kk + KK.T @ Qu + Qux.T @ kk
        Vxx_new = Qxx + KK.T @ Quu @ KK + KK.T @ Qux + Qux.T @ KK
        dV_new = dV + ca.dot(kk, Qu) + 0.5 * ca.bilin(Quu, kk, kk)
        return ca.Function(
            "backward_step",
            [Vx, Vxx, dV, ok, A, B, g, H, u, mu],
            [Vx_new, 0.5 * (Vxx_new + Vxx_new.T), dV_new, ca.fmin(ok, minor), ca.vec(KK), kk],
        )

    def _iteration_function(
        self, D: ca.Function, E_fn: ca.Function, rollout: ca.Function
    ) -> ca.Function:
        """One iLQR iteration as a single call: the stage derivatives along (X, U), the
        backward pass over the stages in reverse (a mapaccum), and the rollout of the full
        step alpha = 1, with its cost."""
        N, nx, nu, nr = self.N, self.nx, self.nu, self.prob.nr
        nf = len(self._fractions)
        x0, X, U = ca.MX.sym("x0", nx), ca.MX.sym("X", nx, N + 1), ca.MX.sym("U", nu, N)
        times, R = ca.MX.sym("t", 1, N), ca.MX.sym("R", nr, N * nf)
        rT, mu = ca.MX.sym("rT", nr), ca.MX.sym("mu")
        A, B, g, H = D(X[:, :N], U, times, R)

        def reverse(M: ca.MX, width: int) -> ca.MX:
            return ca.horzcat(*reversed(ca.horzsplit(M, width)))

        _, Vx_N, Vxx_N = E_fn(X[:, N], rT)
        back = self._backward_step().mapaccum("backward", N, 4)
        out = back(
            Vx_N,
            Vxx_N,
            0,
            1e300,
            reverse(A, nx),
            reverse(B, nu),
            reverse(g, 1),
            reverse(H, nx + nu),
            reverse(U, 1),
            ca.repmat(mu, 1, N),
        )
        dV, ok = out[2][:, -1], out[3][:, -1]
        K, k = reverse(out[4], 1), reverse(out[5], 1)
        Xa, Ua, Ja = rollout(x0, U, X[:, :N], k, K, times, R, rT, ALPHAS[0])
        return ca.Function(
            "ilqr_iteration",
            [x0, X, U, times, R, rT, mu],
            [K, k, dV, ok, Xa, Ua, Ja],
            ["x0", "X", "U", "t", "R", "rT", "mu"],
            ["K", "k", "dV", "ok", "Xa", "Ua", "Ja"],
        )

    def _references(self, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """References at every RK fraction of every step, (N nf, nr) with step k in rows
        k nf .. (k+1) nf - 1, and at the end of the horizon."""
        pr = self.prob
        steps = np.arange(self.N)[:, None] + self._fractions[None, :]
        times = t0 + self.dt * steps.ravel()
        if not pr.nr:
            return np.zeros((times.size, 0)), np.zeros(0)
        end = pr.reference_samples(np.array([t0 + self.N * self.dt]))[0]
        return pr.reference_samples(times), end

    def plan(self, x0, t0: float = 0.0, U0: np.ndarray | None = None) -> ILQRResult:
        """Minimise the discrete cost from x0, starting from the controls U0 (N, nu)."""
        x0 = finite_vector(x0, "initial state", self.nx)
        t0 = real(t0, "t0")
        N = self.N
        ro, it = self._rollout, self._iterate
        R, RT = self._references(t0)
        for f in (ro, it):
            f.inputs["x0"][:] = x0
            f.inputs["t"][:, 0] = t0 + self.dt * np.arange(N)
            f.inputs["R"][:] = R
            f.inputs["rT"][:] = RT
        ro.inputs["U"][:] = self.prob.u_guess if U0 is None else U0
        ro.inputs["alpha"][:] = 1.0
        ro()
        X, U = ro.outputs["X_roll"].copy(), ro.outputs["U_roll"].copy()
        J = float(ro.outputs["J"][0])
        mu = self.mu0
        iterations, converged = 0, False
        for iterations in range(1, self.max_iter + 1):  # noqa: B007 - the count is returned
            it.inputs["X"][:], it.inputs["U"][:], it.inputs["mu"][:] = X, U, mu
            it()
            if not it.outputs["ok"][0] > 0:  # Q_uu is not positive definite: regularise more
                mu = max(10 * mu, 1e-6)
                continue
            dV, out = float(it.outputs["dV"][0]), it.outputs
            slope = 1e-4 * max(-dV, 0.0)
            if not out["Ja"][0] < J - min(slope, 1e-12 * abs(J)):
                out = self._line_search(X, U)
            Ja = out["Ja"].ravel()
            alphas = ALPHAS[: Ja.size] if Ja.size == 1 else ALPHAS[1:]
            accept = (Ja < J - alphas * slope) | (Ja < J - 1e-12 * abs(J))
            if not accept.any():
                mu = max(10 * mu, 1e-6)
                if mu > 1e8:
                    break
                continue
            i = int(np.argmax(accept))
            decrease = J - Ja[i]
            X = out["Xa"][i * (N + 1) : (i + 1) * (N + 1)].copy()
            U, J = out["Ua"][i * N : (i + 1) * N].copy(), float(Ja[i])
            mu = max(mu / 10, self.mu0)
            if decrease < self.tol * max(1.0, abs(J)):
                converged = True
                break
        return ILQRResult(X, U, J, iterations, converged)

    def _line_search(self, X: np.ndarray, U: np.ndarray) -> dict[str, np.ndarray]:
        """The rollouts of the shorter steps with the gains of the last iteration."""
        it, ls = self._iterate, self._search
        for name in ("x0", "t", "R", "rT", "K", "k"):
            ls.inputs[name][:] = (it.inputs | it.outputs)[name]
        ls.inputs["U"][:], ls.inputs["X"][:] = U, X[:-1]
        ls()
        return ls.outputs

    def _repr_rows(self) -> list[tuple[str, str]]:
        return [
            ("horizon", f"N = {self.N} steps, T = {self.N * self.dt:.4g} s"),
            ("stopping", f"max_iter = {self.max_iter}, tol = {self.tol:.3g}"),
        ]

    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        """Plan from x (warm-started by the previous plan shifted one step); apply u_0."""
        U0 = None if self._U is None else np.vstack([self._U[1:], self._U[-1:]])
        start = time.perf_counter()
        t = real(t, "t")
        res = self.plan(x, t, U0)
        self._U = res.u
        self.last = StepInfo(
            success=res.converged,
            status="converged" if res.converged else "max_iter",
            iterations=res.iterations,
            solve_time=time.perf_counter() - start,
            cost=res.cost,
            plan=(t + self.dt * np.arange(self.N + 1), res.x, res.u),
        )
        return res.u[0]

    def reset(self) -> None:
        self._U = None
