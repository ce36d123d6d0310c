"""How the loop is closed: MPC, LQR and iLQR controllers, plants, the closed loop, traces."""

from .controller import Controller, Feedback, StepInfo
from .linear import LinearMPC
from .loop import closed_loop
from .mpc import MPC
from .plant import ModelPlant, Plant
from .trace import Trace

__all__ = [
    "MPC",
    "Controller",
    "Feedback",
    "LinearMPC",
    "ModelPlant",
    "Plant",
    "StepInfo",
    "Trace",
    "closed_loop",
]
