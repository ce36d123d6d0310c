"""Re-simulation of a Solution's control with a high-accuracy integrator.

x' = f(x, u*(t), p, t) is integrated interval by interval with scipy's DOP853 (rtol 1e-10)
from the solution's x(t0), with u*(t) evaluated exactly as the backend parameterises it.
The result tells what the grid hides: the final-state error and the path-constraint
violation between the grid points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .solution import Solution


@dataclass
class Resimulation:
    t: np.ndarray
    x: np.ndarray
    final_error: float
    path_violation: float


def resimulate(sol: Solution, points_per_interval: int = 10, rtol: float = 1e-10) -> Resimulation:
    """Integrate the optimal control accurately; compare with the transcription's states."""
    nlp = sol.nlp
    pr = nlp.prob
    pv = sol.p[nlp.param_slices["p"]]
    t0, T = sol.t[0], sol.T

    def u_of(t: float) -> np.ndarray:
        return sol.control(t)

    def r_of(t: float) -> np.ndarray:
        if not pr.nr:
            return np.zeros(0)
        return pr.reference_samples(np.array([t]))[0]

    def rhs(t, x, k):
        tau = np.clip((t - t0) / T, sol.t_tau[k] + 1e-12, sol.t_tau[k + 1] - 1e-12)
        tt = t0 + tau * T
        return np.array(pr.f(x, u_of(tt), pv, tt, r_of(tt))).ravel()

    ts, xs = [sol.t[:1]], [sol.x[:1]]
    x = sol.x[0].copy()
    for k in range(len(sol.t) - 1):
        a, b = sol.t[k], sol.t[k + 1]
        te = np.linspace(a, b, points_per_interval + 1)[1:]
        out = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=rtol, atol=rtol, t_eval=te, args=(k,))
        ts.append(out.t)
        xs.append(out.y.T)
        x = out.y[:, -1]
    t_all, x_all = np.concatenate(ts), np.vstack(xs)
    viol = 0.0
    if pr.h.numel_out(0):
        hmap = pr.h.map(len(t_all))
        U = np.stack([u_of(min(t, t0 + T)) for t in t_all])
        R = pr.reference_samples(t_all) if pr.nr else np.zeros((len(t_all), 0))
        H = np.array(hmap(x_all.T, U.T, np.tile(pv[:, None], len(t_all)), t_all[None, :], R.T))
        viol = float(max(0.0, np.max(H - pr.h_ub[:, None]), np.max(pr.h_lb[:, None] - H)))
    bx = np.maximum(x_all - pr.x_ub, pr.x_lb - x_all)
    viol = max(viol, float(np.max(bx, initial=0.0)))
    return Resimulation(t_all, x_all, float(np.max(np.abs(x - sol.x[-1]))), viol)


def interval_errors(sol: Solution, rtol: float = 1e-10) -> np.ndarray:
    """The local error of each interval k: x' = f(x, u*(t), p, t) integrated accurately
    from the solution's node state x_k over [t_k, t_k+1] against its x_k+1, as
    max_i |x_sim,i(t_k+1) - x_k+1,i| / (1 + max_t |x_i(t)|) (Betts' relative-absolute error).

    All intervals are integrated at once, as one system in the local time s in [0, 1]
    (dx_k/ds = h_k f), with DOP853 and the exact control pieces of the Solution.
    """
    nlp = sol.nlp
    pr = nlp.prob
    pv = sol.p[nlp.param_slices["p"]]
    N, nx = len(sol.t) - 1, pr.nx
    t0, T = sol.t[0], sol.T
    tau0, dtau = sol.t_tau[:-1], np.diff(sol.t_tau)
    f = pr.f.map(N)
    C = sol.control_pieces()
    n = C.shape[1]

    def rhs(s: float, z: np.ndarray) -> np.ndarray:
        s = float(np.clip(s, 0.0, 1.0))
        t = t0 + T * (tau0 + s * dtau)
        basis = np.polynomial.chebyshev.chebvander(np.array([2 * s - 1]), n - 1)[0]
        U = np.einsum("j,kju->uk", basis, C)
        R = pr.reference_samples(t).T if pr.nr else np.zeros((0, N))
        X = z.reshape(N, nx).T
        F = np.array(f(X, U, np.tile(pv[:, None], N), t.reshape(1, -1), R))
        return (F * (T * dtau)).T.ravel()

    out = solve_ivp(rhs, (0.0, 1.0), sol.x[:-1].ravel(), method="DOP853", rtol=rtol, atol=rtol)
    end = out.y[:, -1].reshape(N, nx)
    scale = 1.0 + np.max(np.abs(sol.x_fine), axis=0)
    return np.max(np.abs(end - sol.x[1:]) / scale, axis=1)
