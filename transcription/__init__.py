"""How an OCP becomes finite: pluggable transcriptions into Ipopt NLPs and their Solution."""

from .base import METHODS, Context, Transcription, get_method, register
from .collocation import Collocation
from .integrators import RungeKutta
from .ipopt import IpoptSolver
from .nlp import NLP, nlp_parameters
from .parametric import PiecewiseConstant, PolynomialControl
from .shooting import MultipleShooting, SingleShooting
from .simulate import resimulate
from .solution import Solution
from .solve import solve

__all__ = [
    "METHODS",
    "NLP",
    "Collocation",
    "Context",
    "IpoptSolver",
    "MultipleShooting",
    "PiecewiseConstant",
    "PolynomialControl",
    "RungeKutta",
    "SingleShooting",
    "Solution",
    "Transcription",
    "get_method",
    "nlp_parameters",
    "register",
    "resimulate",
    "solve",
]
