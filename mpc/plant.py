"""The plant interface: what a controller's loop is closed against."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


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
    @abstractmethod
    def t(self) -> float:
        """The current time in seconds."""

    @abstractmethod
    def apply(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold control ``u`` for ``dt`` seconds; return the measured state afterwards."""
