"""Moving-horizon estimation: an OCP over the past window, solved by the project's transcriptions.

At time t_k with the last M + 1 measurements y_{k-M}..y_k (one sampling period dt apart) and
the commands u_{k-M}..u_{k-1} that acted between them, the MHE solves

    min   |z_0 - zbar|^2_{Pbar^-1} + sum_{j<M} |w_j|^2_{Q^-1} + sum_{j<=M} |y_j - h(z_j)|^2_{R^-1}
    s.t.  z' = f_z(z, u_j, w_j, t) on interval j (u_j fixed to the data, w_j held),
          z_lb <= z_j <= z_ub,

and returns z_M, the estimate at t_k. It is stated as an 'OCP' (states z, controls (u, w),
the data [a_j; y_j] a reference sampled at the nodes with a_j = 1 at the first node and 0
elsewhere, so the stage cost a |S (z - zbar)|^2 + |r^-1 (y - h)|^2 + |q^-1 w|^2 carries the
arrival cost, S' S = Pbar^-1) and transcribed by any transcription with one control per
interval (shooting, collocation); the known commands are fixed by equal bounds, and each
solve is warm-started by the NLP's shift of the previous window.

The arrival cost is the filtering update: zbar = F(z_{k-M-1}, u_{k-M-1}) and
Pbar = A P_{k-M-1} A' + G Q G' from the MHE's own estimate one step before the window and the
covariance of an EKF run along the MHE's estimates (the first window uses the prior of
'reset'). On a linear model with Gaussian noise this is the full-information estimate, so
the MHE equals the Kalman filter; its state bounds keep it feasible where the EKF is not.
Until M + 1 measurements have arrived (and when a solve fails) the estimate is the EKF's.
"""

from __future__ import annotations

from collections import deque

import casadi as ca
import numpy as np

from nmpc.ocp.problem import OCP, CompiledOCP
from nmpc.ocp.validate import integer, positive
from nmpc.transcription import get_method
from nmpc.transcription.nlp import nlp_parameters
from nmpc.transcription.solvers import get_solver

from .ekf import EKF
from .estimation import Estimator, register

#: solver options of the window NLP (on top of the warm-start options)
MHE_OPTIONS = {"tol": 1e-10, "max_iter": 100}


class _WindowSolver:
    """Ipopt on the window NLP, warm-started; each solve writes the variable bounds (the
    known commands are fixed through them) into the solver's buffers."""

    def __init__(self, nlp, options: dict) -> None:
        warm = get_solver("ipopt").warm_start_options()
        self.solver = get_solver("ipopt", **{**warm, **MHE_OPTIONS, **options}).prepare(nlp)

    def solve(self, p, w0, lam_x, lam_g, lbw, ubw):
        b = self.solver.buffers
        b["lbx"][:], b["ubx"][:] = lbw, ubw
        return self.solver.solve(p, w0, lam_x, lam_g)


def window_solver(nlp, options: dict) -> _WindowSolver:
    """The NLP solver of the window (the one place that names it)."""
    return _WindowSolver(nlp, options)


@register("mhe")
class MHE(Estimator):
    """Moving-horizon estimator of an OCP's model over 'window' sampling periods of 'dt'.

    'method': a transcription (name, spec, class or instance) with one control per interval;
    'options': solver options; 'substeps': RK4 steps of the EKF that supplies the arrival
    covariance; the other options are those of 'Estimator'. 'last' tells whether the last
    estimate came from the window NLP ('mhe'), the EKF while the window fills ('ekf'), or the
    EKF after a failed solve ('ekf-fallback'), with the solver's iterations and time.
    """

    def __init__(
        self,
        ocp: OCP | CompiledOCP,
        *,
        dt: float,
        window: int = 10,
        method="multiple_shooting",
        options: dict | None = None,
        substeps: int = 4,
        **model_options,
    ) -> None:
        self.dt = positive(dt, "dt")
        self.window = integer(window, "window", minimum=1)
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict of solver options, got {options!r}")
        get_solver("ipopt", **(options or {}))  # unknown or ill-typed options fail here
        self.ekf = EKF(ocp, substeps=substeps, **model_options)
        super().__init__(ocp, **model_options)
        m = self.model
        self.method = get_method(method, N=self.window).for_mpc()  # one held control per period
        self.nlp = self.method.transcribe(self._window_ocp())
        u_slots = sorted((s for s in self.nlp.w_slots if s.kind == "u"), key=lambda s: s.tau)
        if len(u_slots) != self.window or any(
            abs(s.tau - j / self.window) > 1e-9 for j, s in enumerate(u_slots)
        ):
            raise ValueError(
                f"the MHE needs a transcription with one control per interval (shooting, "
                f"collocation); {self.method!r} has {len(u_slots)} control slots"
            )
        self._u_index = np.array([s.index[: m.nu] for s in u_slots], dtype=int)
        index, taus = self.nlp.state_slots
        last = np.flatnonzero(np.isclose(taus, 1.0))
        self._last_node = index[last[0]] if last.size else None  # none in single shooting
        self.solver = window_solver(self.nlp, dict(options or {}))

    def _window_ocp(self) -> OCP:
        """The estimation problem over one window as an OCP."""
        m = self.model
        ocp = OCP("mhe")
        z = ocp.state("z", m.nz, lb=m.z_lb, ub=m.z_ub, scale=m.z_scale)
        u = ocp.control("u", m.nu) if m.nu else ca.SX(0, 1)
        w = ocp.control("w", m.nz, scale=m.q)
        data = ocp.reference("data", np.zeros(1 + m.ny))
        zbar = ocp.parameter("zbar", m.nz)
        S = ca.reshape(ocp.parameter("S", m.nz * m.nz), m.nz, m.nz)
        ocp.dynamics(m.f(z, u, w, ocp.t))
        misfit = ca.sumsqr((data[1:] - m.h(z)) / ca.DM(m.r))
        arrival = data[0] * ca.sumsqr(ca.mtimes(S, z - zbar))
        ocp.stage_cost(arrival + misfit + ca.sumsqr(w / ca.DM(m.q)))
        ocp.terminal_cost(misfit)
        ocp.horizon(self.window * self.dt)
        return ocp

    def reset(self, x0: np.ndarray, t0: float = 0.0, P0: np.ndarray | None = None, d0=None) -> None:
        super().reset(x0, t0, P0, d0)
        if hasattr(self, "ekf"):
            self.ekf.reset(x0, t0, P0, d0)
        #: the last M + 1 samples (t, y, u that acted since the previous one)
        self._data: deque = deque(maxlen=self.window + 1)
        #: (z, P) after each of the last M + 2 updates, for the arrival cost
        self._history: deque = deque(maxlen=self.window + 2)
        self._prior = (self.z.copy(), self.P.copy())
        self._warm = None
        self.last = {"source": "prior", "iterations": 0, "solve_time": 0.0}

    def update(self, y: np.ndarray, u: np.ndarray | None, t: float):
        y, u, h = self._inputs(y, u, t)
        if h > 0 and abs(h - self.dt) > 1e-9 * max(1.0, self.dt):
            raise ValueError(f"the MHE samples every dt = {self.dt} s; this update is {h} s later")
        ze, Pe = self.ekf.update(y, u, t)
        self._data.append((float(t), y, u))
        self.z, self.P = ze, Pe
        self.last = {"source": "ekf", "iterations": 0, "solve_time": 0.0}
        if len(self._data) == self.window + 1:
            res, X = self._solve()
            if res.success:
                self.z = X[:, -1]
                self.ekf.z = self.z.copy()
                source = "mhe"
            else:
                source = "ekf-fallback"
            self.last = {
                "source": source,
                "iterations": res.iterations,
                "solve_time": res.solve_time,
                "status": res.status,
            }
        self._history.append((self.z.copy(), self.P.copy()))
        self.t, self.updates = float(t), self.updates + 1
        return self.z.copy(), self.P.copy()

    def _arrival(self) -> tuple[np.ndarray, np.ndarray]:
        """(zbar, Pbar) at the window's first node: the prediction from the estimate one step
        before it, or the prior of 'reset' if the window starts there."""
        if len(self._history) < self.window + 1:
            return self._prior
        z, P = self._history[-self.window - 1]
        t0, _, u0 = self._data[0]
        return self.ekf.predict(z, P, u0, t0 - self.dt, self.dt)

    def _solve(self):
        """Solve the window NLP; return the solver's result and the node states (nz, M + 1)."""
        m, nlp = self.model, self.nlp
        zbar, Pbar = self._arrival()
        L = np.linalg.cholesky(0.5 * (Pbar + Pbar.T))
        S = np.linalg.solve(L, np.eye(m.nz))  # S' S = Pbar^-1
        t0 = self._data[0][0]
        p = nlp_parameters(nlp, None, {"zbar": zbar, "S": S.ravel(order="F")}, t0)
        times = t0 + self.window * self.dt * nlp.reference_taus
        nodes = t0 + self.dt * np.arange(self.window + 1)
        Y = np.array([y for _, y, _ in self._data])
        data = np.column_stack(
            [np.isclose(nlp.reference_taus, 0.0).astype(float)]
            + [np.interp(times, nodes, Y[:, i]) for i in range(m.ny)]
        )
        p[nlp.param_slices["r"]] = data.ravel()
        lbw, ubw = nlp.lbw.copy(), nlp.ubw.copy()
        if m.nu:
            U = np.array([u for _, _, u in list(self._data)[1:]]) / nlp.u_scale[: m.nu]
            lbw[self._u_index] = U
            ubw[self._u_index] = U
        if self._warm is None:  # the estimates so far at the nodes, interpolated between
            Z = np.array([z for z, _ in list(self._history)[-self.window :]] + [self.z])
            index, taus = nlp.state_slots
            w0 = nlp.w0.copy()
            w0[index] = (
                np.column_stack(
                    [
                        np.interp(taus * self.window, np.arange(self.window + 1), Z[:, i])
                        for i in range(m.nz)
                    ]
                )
                / nlp.x_scale
            )
            lam_x = lam_g = None
        else:
            w, lx, lg = self._warm
            w0, lam_x, lam_g = nlp.shift_w @ w, nlp.shift_w @ lx, nlp.shift_g @ lg
            if self._last_node is not None:
                w0[self._last_node] = self.z / nlp.x_scale
        w0 = np.clip(w0, lbw, ubw)
        res = self.solver.solve(p, w0, lam_x, lam_g, lbw, ubw)
        if res.success:
            self._warm = (res.w, res.lam_x, res.lam_g)
        X = np.array(nlp.trajectory(res.w, p)[1])
        return res, X
