"""The extended Kalman filter on the sampled model, with its Jacobians from CasADi.

Prediction over h with the command u held and the process noise w held (w ~ N(0, Q),
Q = diag(q^2)), z+ = F(z, u, w, t, h) by RK4 ('nmpc.mpc.discrete'):

    z- = F(z, u, 0, t, h),   A = dF/dz,   G = dF/dw,   P- = A P A' + G Q G';

correction with y = h(z) + v, v ~ N(0, R), R = diag(r^2), C = dh/dz at z-:

    S = C P- C' + R,   K = P- C' S^-1,   z = z- + K (y - h(z-)),
    P = (I - K C) P- (I - K C)' + K R K'   (Joseph's form, symmetric and positive).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from nmpc.ocp.problem import OCP, CompiledOCP
from nmpc.ocp.validate import integer

from .discrete import sampled_model
from .estimation import Estimator, register


@register("ekf")
class EKF(Estimator):
    """Extended Kalman filter of an OCP's model; 'substeps' RK4 steps per update (the other
    options are those of 'Estimator')."""

    def __init__(self, ocp: OCP | CompiledOCP, *, substeps: int = 4, **options) -> None:
        substeps = integer(substeps, "substeps", minimum=1)
        super().__init__(ocp, **options)
        m = self.model
        z, u, w, t = (ca.SX.sym(n, k) for n, k in (("z", m.nz), ("u", m.nu), ("w", m.nz), ("t", 1)))
        uw = ca.vertcat(u, w)
        f = ca.Function("f", [z, uw, ca.SX(0, 1), t], [m.f(z, u, w, t)])
        F = sampled_model(f, substeps)
        h = ca.SX.sym("h")
        zn = F(z, uw, ca.DM(0, 1), t, h)
        outs = ca.substitute([zn, ca.jacobian(zn, z), ca.jacobian(zn, w)], [w], [ca.SX.zeros(m.nz)])
        self._predict = ca.Function("ekf_predict", [z, u, t, h], outs)
        y = m.h(z)
        self._output = ca.Function("ekf_output", [z], [y, ca.jacobian(y, z)])
        self.Q = np.diag(m.q**2)
        self.R = np.diag(m.r**2)

    def predict(self, z: np.ndarray, P: np.ndarray, u: np.ndarray, t: float, h: float):
        """(z-, P-) at t + h from (z, P) at t with the command u held."""
        zn, A, G = (np.array(v) for v in self._predict(z, u, t, h))
        Pn = A @ P @ A.T + G @ self.Q @ G.T
        return zn.ravel(), 0.5 * (Pn + Pn.T)

    def correct(self, z: np.ndarray, P: np.ndarray, y: np.ndarray):
        """(z, P) after the measurement y."""
        yh, C = (np.array(v) for v in self._output(z))
        S = C @ P @ C.T + self.R
        K = np.linalg.solve(S, C @ P).T
        I_KC = np.eye(self.nz) - K @ C
        Pn = I_KC @ P @ I_KC.T + K @ self.R @ K.T
        return z + K @ (y - yh.ravel()), 0.5 * (Pn + Pn.T)

    def update(self, y: np.ndarray, u: np.ndarray | None, t: float):
        y, u, h = self._inputs(y, u, t)
        if h > 0:
            self.z, self.P = self.predict(self.z, self.P, u, self.t, h)
        self.z, self.P = self.correct(self.z, self.P, y)
        self.t, self.updates = float(t), self.updates + 1
        return self.z.copy(), self.P.copy()
