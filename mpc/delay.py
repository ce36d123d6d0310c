"""Compensation of a known actuation delay around any controller.

A command sent at t_j acts on the plant from t_j + tau until the next command takes over, with

    tau = delay dt + delay_time [+ the computation time of the step, by option].

At t_k the commands that act over [t_k, t_k + tau) have all been sent already: the buffer.
The state at the moment the new command takes effect is predicted by integrating the model
over them, segment by segment (a buffered command u_j acting for s_j seconds),

    x^(t_k + tau) = F(... F(F(x_k, u_a, t_k, s_a), u_b, t_k + s_a, s_b) ...),

with F the sampled model of 'nmpc.mpc.discrete', and the inner controller is solved from that
predicted state at that time: u_k = inner.step(x^(t_k + tau), t_k + tau). On a perfect model
the inner controller then sees exactly the state its command will act on, so the delayed loop
reproduces the undelayed one shifted by tau.
"""

from __future__ import annotations

import copy
import time

import numpy as np

from nmpc.ocp.problem import OCP, CompiledOCP
from nmpc.ocp.validate import finite_vector, integer, nonnegative, real

from .controller import Controller
from .discrete import model_dynamics, sampled_model


class DelayCompensation(Controller):
    """'controller' (MPC on any transcription, LQR, iLQR, ...) behind a known actuation delay.

    'model': the OCP whose dynamics predict over the delay (usually the controller's own);
    'delay': whole control periods; 'delay_time': seconds on top; 'computation': also
    the time the step itself takes until its command is applied, a fixed number of seconds or
    'measured' (the wall time of the previous inner step); 'u0': the command acting before
    the first one (default the model's control guess); 'params': model parameters of the
    prediction (default the controller's own); 'substeps': RK4 steps per control period.

    'last' is the inner controller's step information (its plan starts at t + tau from the
    predicted state) with 'extra["predicted_state"]' and 'extra["delay"]' (tau, s).
    """

    def __init__(
        self,
        controller: Controller,
        model: OCP | CompiledOCP,
        delay: int = 0,
        *,
        delay_time: float = 0.0,
        computation: float | str | None = None,
        u0: np.ndarray | None = None,
        params: dict | None = None,
        substeps: int = 4,
    ) -> None:
        if not isinstance(controller, Controller):
            raise TypeError(f"controller must be a Controller, got {type(controller).__name__}")
        if not isinstance(model, (OCP, CompiledOCP)):
            raise TypeError(f"model must be an OCP or a CompiledOCP, got {type(model).__name__}")
        delay = integer(delay, "delay", minimum=0)
        delay_time = nonnegative(delay_time, "delay_time")
        substeps = integer(substeps, "substeps", minimum=1)
        if computation is not None and computation != "measured":
            if isinstance(computation, str) or not (np.isfinite(computation) and computation >= 0):
                raise ValueError(
                    f"computation must be None, 'measured' or a time >= 0, got {computation!r}"
                )
        prob = model.compile() if isinstance(model, OCP) else model
        if (prob.nx, prob.nu) != (controller.nx, controller.nu):
            raise ValueError(
                f"the model has {prob.nx} states and {prob.nu} controls, the controller "
                f"{controller.nx} and {controller.nu}"
            )
        self.controller, self.model = controller, prob
        self.nx, self.nu, self.dt = controller.nx, controller.nu, controller.dt
        self.delay, self.delay_time, self.computation = int(delay), float(delay_time), computation
        self.params = dict(params if params is not None else getattr(controller, "params", {}))
        self.u0 = prob.u_guess if u0 is None else finite_vector(u0, "u0", self.nu)
        self._F = sampled_model(model_dynamics(prob), substeps)
        self.substeps = int(substeps)
        self.reset()

    @property
    def shifts_by_interval(self) -> bool:
        return self.controller.shifts_by_interval

    @property
    def prob(self) -> CompiledOCP:
        """The compiled OCP (for the trace's names and limits)."""
        return getattr(self.controller, "prob", self.model)

    def reset(self) -> None:
        self.controller.reset()
        #: (time from which it acts, command), in time order
        self._buffer: list[tuple[float, np.ndarray]] = [(-np.inf, self.u0.copy())]
        self._compute = 0.0
        self.last = self.controller.last

    def tau(self) -> float:
        """The delay from sending a command to its action (s)."""
        extra = self._compute if self.computation == "measured" else (self.computation or 0.0)
        return self.delay * self.dt + self.delay_time + extra

    def segments(self, t0: float, t1: float) -> list[tuple[float, float, np.ndarray]]:
        """The buffered commands acting over [t0, t1): (start, length, command) pieces."""
        starts = [s for s, _ in self._buffer]
        i = int(np.searchsorted(starts, t0 + 1e-12, side="right")) - 1
        out = []
        for j in range(max(i, 0), len(self._buffer)):
            a = max(self._buffer[j][0], t0)
            b = min(self._buffer[j + 1][0] if j + 1 < len(self._buffer) else np.inf, t1)
            if b > a + 1e-12:
                out.append((a, b - a, self._buffer[j][1]))
        return out

    def predict(self, x: np.ndarray, t: float, tau: float, params: dict | None = None):
        """x^(t + tau): the model driven from x by the buffered commands acting until then."""
        p = self.model.parameter_vector({**self.params, **(params or {})})
        lo, hi = self.model.u_lb, self.model.u_ub
        for start, length, u in self.segments(t, t + tau):
            n = max(1, int(np.ceil(length / self.dt - 1e-9)))
            for k in range(n):  # at most one control period per step of F
                x = np.array(
                    self._F(x, np.clip(u, lo, hi), p, start + k * length / n, length / n)
                ).ravel()
        return x

    def step(self, x: np.ndarray, t: float = 0.0, params: dict | None = None) -> np.ndarray:
        """Predict the state at t + tau over the buffer; solve the inner controller there."""
        x = finite_vector(x, "measured state", self.nx)
        t = real(t, "t")
        tau = self.tau()
        xp = self.predict(x, t, tau, params) if tau > 0 else x
        start = time.perf_counter()
        if params is None:
            u = self.controller.step(xp, t + tau)
        else:
            u = self.controller.step(xp, t + tau, params=params)
        self._compute = time.perf_counter() - start
        u = np.asarray(u, float).ravel()
        self._buffer = [b for b in self._buffer if b[0] < t + tau - 1e-12]
        self._buffer.append((t + tau, u.copy()))
        keep = max(0, int(np.searchsorted([s for s, _ in self._buffer], t + 1e-12)) - 1)
        self._buffer = self._buffer[keep:]
        inner = self.controller.last
        self.last = copy.copy(inner)
        self.last.extra = {**inner.extra, "predicted_state": xp, "delay": tau}
        return u

    def acting(self, u: np.ndarray, t: float, dt: float) -> np.ndarray:
        """The command acting over [t, t + dt): the buffered one a delay earlier, averaged
        over time where a command takes over inside the period."""
        pieces = self.segments(t, t + dt)
        total = sum(length for _, length, _ in pieces)
        return sum(length * v for _, length, v in pieces) / total

    def margins(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        return self.controller.margins(x, u, t)
