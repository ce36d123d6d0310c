"""How an OCP becomes finite: pluggable transcriptions into NLPs, pluggable NLP solvers, and
the Solution."""

from .base import METHODS, Context, Transcription, get_method, register
from .collocation import Collocation
from .fatrop import Fatrop
from .integrators import RungeKutta
from .ipopt import Ipopt
from .layout import LayoutError, StageLayout, stage_layout
from .nlp import NLP, nlp_parameters
from .nlpsolver import NLPSolver
from .parametric import PiecewiseConstant, PolynomialControl
from .rti import RTI, RTISolver
from .shooting import MultipleShooting, SingleShooting
from .simulate import resimulate
from .solution import Solution
from .solve import OCPSolver, prepare, solve
from .solvers import OUTCOMES, SOLVERS, Solver, SolveResult, get_solver, register_solver
from .sqp import SQP

__all__ = [
    "METHODS",
    "NLP",
    "OUTCOMES",
    "RTI",
    "SOLVERS",
    "SQP",
    "Collocation",
    "Context",
    "Fatrop",
    "Ipopt",
    "LayoutError",
    "MultipleShooting",
    "NLPSolver",
    "OCPSolver",
    "PiecewiseConstant",
    "PolynomialControl",
    "RTISolver",
    "RungeKutta",
    "SingleShooting",
    "Solution",
    "SolveResult",
    "Solver",
    "StageLayout",
    "Transcription",
    "get_method",
    "get_solver",
    "nlp_parameters",
    "prepare",
    "register",
    "register_solver",
    "resimulate",
    "solve",
    "stage_layout",
]
