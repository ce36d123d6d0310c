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

    @abstractmethod
    def step(self, x: np.ndarray, t: float = 0.0) -> np.ndarray:
        """The control to apply at time ``t`` in measured state ``x``."""

    def reset(self) -> None:  # noqa: B027 - optional hook, stateless controllers keep it
        """Forget warm starts and history (default: nothing to forget)."""

    def margins(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """Constraint margins (negative where violated) at (x, u, t); none by default."""
        return np.zeros(0)
