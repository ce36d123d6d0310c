"""Controllers: one ``step(x, t) -> u`` interface for MPC, LQR and iLQR."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np


@dataclass
class StepInfo:
    """What the last ``step`` did: solver status and the predicted plan."""

    success: bool = True
    fallback: bool = False
    status: str = ""
    iterations: int = 0
    solve_time: float = 0.0
    cost: float = float("nan")
    plan_t: np.ndarray | None = None
    plan_x: np.ndarray | None = None
    plan_u: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


class Controller(ABC):
    """Maps a measured state (and time) to the control to apply now."""

    nx: int
    nu: int
    dt: float
    last: StepInfo
    #: whether the controller's warm start assumes one interval dt per step
    shifts_by_interval: bool = False

    @abstractmethod
    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The control to apply at time ``t`` in measured state ``x``."""

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless controllers keep it
        """Forget warm starts and history (default: nothing to forget)."""

    def margins(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """Constraint margins (negative where violated) at (x, u, t); none by default."""
        return np.zeros(0)

    def acting(self, u: np.ndarray, t: float, dt: float) -> np.ndarray:
        """The command acting on the plant over [t, t + dt) once 'u' is sent at t (what an
        estimator's model is driven by): 'u' itself unless the controller compensates a delay."""
        return u


class Feedback(Controller):
    """A state-feedback policy u = policy(x, t) as a controller (for example an HJB policy)."""

    def __init__(self, policy, nx: int, nu: int, dt: float) -> None:
        self.policy, self.nx, self.nu, self.dt = policy, nx, nu, float(dt)
        self.last = StepInfo()

    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        u = np.asarray(self.policy(np.asarray(x, float), t), float).ravel()
        if u.size != self.nu:
            raise ValueError(f"the policy returned {u.size} controls, expected {self.nu}")
        return u
