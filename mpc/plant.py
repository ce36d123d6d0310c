"""The plant interface: what a controller's loop is closed against."""

from __future__ import annotations

from abc import ABC, abstractmethod

import casadi as ca
import numpy as np

from nmpc.ocp.problem import OCP
from nmpc.ocp.validate import choice, finite_vector, integer, positive, real, vector


class Plant(ABC):
    """A system that is reset to a state, measured, and driven by a held control.

    ``state`` is always expressed in the prediction model's coordinates, so that a
    controller built on an ``OCP`` can use it as its measured initial state.
    """

    nx: int
    nu: int

    @abstractmethod
    def reset(self, x0: np.ndarray, t0: float = 0.0) -> np.ndarray:
        """Put the plant into state ``x0`` at time ``t0``; return the measured state."""

    @property
    @abstractmethod
    def state(self) -> np.ndarray:
        """The current (measured) state in the prediction model's coordinates."""

    @property
    def true_state(self) -> np.ndarray:
        """The noise-free state (by default the measured one: no measurement noise)."""
        return self.state

    @property
    @abstractmethod
    def t(self) -> float:
        """The current time in seconds."""

    @abstractmethod
    def apply(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold control ``u`` for ``dt`` seconds; return the measured state afterwards."""


class ModelPlant(Plant):
    """The OCP's own model x' = f(x, u, p, t) as a plant.

    Integrated with CasADi's CVODES (rtol 1e-10) by default, or RK4 with ``substeps`` steps
    per ``apply`` (``integrator='rk4'``, as benchmarks/PROBLEMS.md's plants). ``params``
    overrides the model parameters (a deliberate mismatch with the controller's model);
    ``noise_std`` adds Gaussian process noise x += noise_std * sqrt(dt) * N(0, I) after each step.
    """

    def __init__(
        self,
        ocp,
        params: dict | None = None,
        integrator: str = "cvodes",
        substeps: int = 10,
        noise_std: float | np.ndarray = 0.0,
        seed: int | None = 0,
    ) -> None:
        choice(integrator, "integrator", ("cvodes", "rk4"))
        substeps = integer(substeps, "substeps", minimum=1)
        if params is not None and not isinstance(params, dict):
            raise TypeError(f"params must be a dict of parameter values, got {params!r}")
        prob = ocp.compile() if isinstance(ocp, OCP) else ocp
        self.prob = prob
        self.nx, self.nu = prob.nx, prob.nu
        noise_std = vector(noise_std, "noise_std", self.nx, broadcast=True)
        if (noise_std < 0).any():
            raise ValueError(f"noise_std must be non-negative, got {noise_std.tolist()}")
        self.p = prob.parameter_vector(params)
        x, u = ca.SX.sym("x", self.nx), ca.SX.sym("u", self.nu)
        t, h = ca.SX.sym("t"), ca.SX.sym("h")
        r = np.zeros(prob.nr)  # plants do not see references
        s = ca.SX.sym("s")  # normalised time in the step: t + s h
        ode = h * prob.f(x, u, self.p, t + s * h, r)
        if integrator == "cvodes":
            dae = {"x": x, "p": ca.vertcat(u, t, h), "t": s, "ode": ode}
            F = ca.integrator("plant", "cvodes", dae, 0.0, 1.0, {"abstol": 1e-10, "reltol": 1e-10})
            self._step = lambda xv, uv, tv, dt: np.array(
                F(x0=xv, p=np.concatenate([uv, [tv, dt]]))["xf"]
            ).ravel()
        else:
            fs = ca.Function("f", [x, u, t, s, h], [ode])
            xk = x
            M = substeps
            for j in range(M):
                s0 = j / M
                k1 = fs(xk, u, t, s0, h)
                k2 = fs(xk + k1 / (2 * M), u, t, s0 + 0.5 / M, h)
                k3 = fs(xk + k2 / (2 * M), u, t, s0 + 0.5 / M, h)
                k4 = fs(xk + k3 / M, u, t, s0 + 1.0 / M, h)
                xk = xk + (k1 + 2 * k2 + 2 * k3 + k4) / (6 * M)
            F = ca.Function("plant", [x, u, t, h], [xk])
            self._step = lambda xv, uv, tv, dt: np.array(F(xv, uv, tv, dt)).ravel()
        self.noise_std = noise_std
        self.rng = np.random.default_rng(seed)
        self._x: np.ndarray | None = None  # until reset
        self._t = 0.0

    def reset(self, x0: np.ndarray, t0: float = 0.0) -> np.ndarray:
        self._x = finite_vector(x0, "plant state", self.nx).copy()
        self._t = real(t0, "t0")
        return self.state

    def _started(self) -> np.ndarray:
        if self._x is None:
            raise ValueError("the plant has no state yet: call plant.reset(x0) first")
        return self._x

    @property
    def state(self) -> np.ndarray:
        return self._started().copy()

    @property
    def t(self) -> float:
        return self._t

    def apply(self, u: np.ndarray, dt: float) -> np.ndarray:
        u = np.clip(finite_vector(u, "control", self.nu), self.prob.u_lb, self.prob.u_ub)
        dt = positive(dt, "dt")
        x = self._step(self._started(), u, self._t, dt)
        if np.any(self.noise_std):
            x = x + self.noise_std * np.sqrt(dt) * self.rng.standard_normal(self.nx)
        if not np.all(np.isfinite(x)):
            raise RuntimeError(f"the model plant diverged at t = {self._t:.3f}: {x}")
        self._x, self._t = x, self._t + dt
        return self.state
