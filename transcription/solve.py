"""One call from an OCP to a Solution."""

from __future__ import annotations

import time

import numpy as np

from nmpc.ocp.problem import OCP

from .base import Transcription, get_method
from .diagnose import explain
from .guess import initial_guess
from .ipopt import IpoptSolver
from .nlp import nlp_parameters
from .refine import as_refinement, refine_mesh
from .solution import Solution


def solve(
    ocp: OCP,
    method: str | Transcription | type[Transcription] = "multiple_shooting",
    N: int | None = None,
    *,
    x0=None,
    params: dict | None = None,
    t0: float | None = None,
    guess=None,
    guess_in: str = "t",
    options: dict | None = None,
    verbose: bool = False,
    refine=None,
    **method_options,
) -> Solution:
    """Transcribe ``ocp`` with ``method`` (a name, class or instance) and solve with Ipopt.

    ``N`` and ``method_options`` configure the backend (``degree=3, scheme='radau'``, ...);
    ``x0`` sets a parametric initial state, ``params`` parameter values, ``guess`` the
    starting point: a Solution of any backend, a state trajectory (a callable of t, or of tau
    in [0, 1] with ``guess_in='tau'``, or an array on the grid) or a dict by variable name
    with 'T' for the final time (see nmpc.transcription.guess); ``options`` Ipopt options
    ('max_iter', 'ipopt.tol', ...).
    ``refine`` (a tolerance or a MeshRefinement) refines the mesh until the local error
    estimate of every interval is below it (nmpc.transcription.refine).
    A failed solve returns a Solution with ``success`` False and Ipopt's status; where the
    start point is not finite-valued or Ipopt met invalid numbers, ``message`` names the
    first offender (nmpc.transcription.diagnose).
    """
    if not isinstance(ocp, OCP):
        raise TypeError(f"solve expects an OCP, got {type(ocp).__name__}")
    if N is not None:
        method_options["N"] = N
    tr = get_method(method, **method_options)
    rule = None if refine is None else as_refinement(refine)
    x0_num = None if x0 is None else np.asarray(x0, float).ravel()

    def solve_on(tr: Transcription, start_guess) -> Solution:
        start = time.perf_counter()
        nlp = tr.transcribe(ocp)
        solver = IpoptSolver(nlp, options, verbose)
        build = time.perf_counter() - start
        p = nlp_parameters(nlp, x0, params, t0)
        w0 = initial_guess(nlp, x0_num, start_guess, guess_in, t0)
        sol = Solution.from_result(nlp, solver.solve(p, w0), p, build)
        explain(sol, w0)
        return sol

    if rule is None:
        return solve_on(tr, guess)
    return refine_mesh(rule, tr, lambda m, g: solve_on(m, guess if g is None else g))
