"""How the loop is closed: MPC, LQR and iLQR controllers, plants, the closed loop, traces."""

from .controller import Controller, Feedback, StepInfo
from .delay import DelayCompensation
from .ekf import EKF
from .estimation import ESTIMATORS, Estimator, get_estimator
from .linear import LinearMPC
from .loop import closed_loop
from .mhe import MHE
from .mpc import MPC
from .plant import ModelPlant, Plant
from .trace import Trace

__all__ = [
    "EKF",
    "ESTIMATORS",
    "MHE",
    "MPC",
    "Controller",
    "DelayCompensation",
    "Estimator",
    "Feedback",
    "LinearMPC",
    "ModelPlant",
    "Plant",
    "StepInfo",
    "Trace",
    "closed_loop",
    "get_estimator",
]
