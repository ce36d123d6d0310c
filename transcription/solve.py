"""From an OCP to a Solution: prepared once, solved many times.

'prepare' transcribes the OCP and builds the solver once; 'OCPSolver.solve' then only writes
the parameters and the starting point and calls the solver; 'solve' is the one-call
convenience; 'OCPSolver.to_function' exports the whole parametric solve as one CasADi
Function, for use inside other CasADi code.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from nmpc.ocp.problem import OCP
from nmpc.ocp.validate import flag, integer, optional, real, vector

from .base import Transcription, get_method
from .buffered import BufferedFunction
from .diagnose import explain
from .guess import check_guess, initial_guess
from .interrupt import interruptible
from .nlp import initial_state_argument, nlp_parameters
from .refine import as_refinement, refine_mesh
from .solution import Solution, solution_function
from .solvers import Solver, get_solver


def configure(
    method, N: int | None, solver, options: dict | None, method_options: dict
) -> tuple[Transcription, Solver]:
    """The transcription (``N`` and ``method_options`` applied) and the solver (its
    ``options`` checked) that a solve or a controller asks for, before anything is built."""
    if options is not None and not isinstance(options, dict):
        raise TypeError(f"options must be a dict of solver options, got {options!r}")
    if N is not None:
        method_options = {**method_options, "N": integer(N, "N", minimum=1)}
    return get_method(method, **method_options), get_solver(solver, **(options or {}))


class OCPSolver:
    """'ocp' transcribed by 'method' and solved by 'solver' (each a name, class,
    instance or spec), built once.

    'options' are the solver's (checked before anything is built), 'compiled' compiles
    the NLP functions to C (cached on disk, see 'codegen'). 'nlp' is the transcribed NLP,
    'solver' the built 'nlpsolver.NLPSolver', 'build_time' the seconds both took.
    """

    def __init__(
        self,
        ocp: OCP,
        method: str | Transcription | type[Transcription] = "multiple_shooting",
        N: int | None = None,
        *,
        solver: str | Solver | type[Solver] = "ipopt",
        options: dict | None = None,
        compiled: bool = False,
        verbose: bool = False,
        **method_options,
    ) -> None:
        if not isinstance(ocp, OCP):
            raise TypeError(f"expected an OCP, got {type(ocp).__name__}")
        self.method, spec = configure(method, N, solver, options, method_options)
        start = time.perf_counter()
        self.nlp = self.method.transcribe(ocp)
        compiled = flag(compiled, "compiled")
        self.solver = spec.prepare(self.nlp, compiled=compiled, verbose=verbose)
        self._evaluate = BufferedFunction(solution_function(self.nlp), self.solver.buffers)
        self._names = {"method": repr(self.method), "solver": repr(spec)}
        self._declared: tuple | None = None  # (x0, t0) and the declared guess's w0
        self.build_time = time.perf_counter() - start

    def parameters(self, x0=None, params: dict | None = None, t0: float | None = None):
        """The NLP parameter vector [t0, x0, p, reference samples]."""
        return nlp_parameters(self.nlp, x0, params, t0)

    def solve(
        self,
        x0=None,
        params: dict | None = None,
        guess=None,
        t0: float | None = None,
        guess_in: str = "t",
    ) -> Solution:
        """Solve from 'x0' (a parametric initial state) with parameter values 'params'
        at start time 't0', starting from 'guess' (any form of nmpc.transcription.guess:
        a Solution of any backend, a trajectory, a dict by variable) or the OCP's declared
        guess. A failed solve is a Solution with 'success' False and, where a NaN or inf is
        to blame, a 'message' naming its first offender. Ctrl-C during the solve raises
        KeyboardInterrupt ('interrupt.Interrupted'), not a failed Solution."""
        check_solve_arguments(x0, params, t0, guess, guess_in)
        p = self.parameters(x0, params, t0)
        x0_num = None if x0 is None else np.asarray(x0, float).ravel()
        if guess is None:  # the declared guess: the same for the same x0 and t0
            key = (None if x0_num is None else x0_num.tobytes(), t0)
            if self._declared is None or self._declared[0] != key:
                self._declared = (key, initial_guess(self.nlp, x0_num, None, guess_in, t0))
            w0 = self._declared[1]
        else:
            w0 = initial_guess(self.nlp, x0_num, guess, guess_in, t0)
        with interruptible():
            res = self.solver.solve(p, w0)
        self._evaluate.run()  # trajectories and violation from the solver's buffers
        sol = Solution.from_result(
            self.nlp, res, p, self.build_time, evaluated=self._evaluate.outputs, **self._names
        )
        explain(sol, w0)
        return sol

    def to_function(self, name: str = "solve") -> ca.Function:
        """The parametric solve as one CasADi Function.

        Inputs: 't0', 'x0' (if the initial state is parametric), 'p' (the model
        parameters), 'r' (the references sampled at t0 + T tau for tau in
        nlp.reference_taus, nr x len(taus), if any) and 'w0' (the starting point, for
        example 'initial_guess(nlp, x0)' or a previous 'w'). Outputs: 'x' (nx x N+1 node
        states), 'u' (nu x N controls), 't' (node times), 'f' (the objective), 'w'.
        """
        nlp, pr = self.nlp, self.nlp.prob
        b = self.solver.buffers
        t0 = ca.MX.sym("t0")
        inputs, names, parts = [t0], ["t0"], [t0]
        if pr.x0_parametric:
            x0 = ca.MX.sym("x0", pr.nx)
            inputs, names, parts = [*inputs, x0], [*names, "x0"], [*parts, x0]
        p = ca.MX.sym("p", pr.np_)
        inputs, names, parts = [*inputs, p], [*names, "p"], [*parts, p]
        if pr.nr:
            r = ca.MX.sym("r", pr.nr, nlp.reference_taus.size)
            inputs, names, parts = [*inputs, r], [*names, "r"], [*parts, ca.vec(r)]
        w0 = ca.MX.sym("w0", nlp.nw)
        P = ca.vertcat(*parts)
        out = self.solver.function()(
            x0=w0, p=P, lbx=b["lbx"], ubx=b["ubx"], lbg=b["lbg"], ubg=b["ubg"]
        )
        t, X, U = nlp.trajectory(out["x"], P)
        return ca.Function(
            name,
            [*inputs, w0],
            [X, U, t, out["f"], out["x"]],
            [*names, "w0"],
            ["x", "u", "t", "f", "w"],
        )


def check_solve_arguments(x0, params, t0, guess, guess_in) -> None:
    """The arguments of a solve that can be checked before anything is built: x0 finite
    numbers, params a dict, t0 a finite time, guess one of the forms nmpc.transcription.guess
    takes."""
    optional(vector, x0, "x0")
    if params is not None and not isinstance(params, dict):
        raise TypeError(f"params must be a dict of parameter values, got {params!r}")
    optional(real, t0, "t0")
    check_guess(guess, guess_in)


def prepare(
    ocp: OCP,
    method: str | Transcription | type[Transcription] = "multiple_shooting",
    N: int | None = None,
    **kwargs,
) -> OCPSolver:
    """An 'OCPSolver': transcribe 'ocp' and build the solver once, to solve many times."""
    return OCPSolver(ocp, method, N, **kwargs)


def solve(
    ocp: OCP,
    method: str | Transcription | type[Transcription] = "multiple_shooting",
    N: int | None = None,
    *,
    solver: str | Solver | type[Solver] = "ipopt",
    x0=None,
    params: dict | None = None,
    t0: float | None = None,
    guess=None,
    guess_in: str = "t",
    options: dict | None = None,
    compiled: bool = False,
    verbose: bool = False,
    refine=None,
    **method_options,
) -> Solution:
    """Transcribe 'ocp' with 'method' (a name, class or instance) and solve it with
    'solver' ('ipopt', 'fatrop', 'sqp', a class, an instance or a spec such as
    'fatrop:max_iter=50') in one call: prepare(...).solve(...).

    'N' and 'method_options' configure the backend (degree=3, scheme='radau', ...); 'x0'
    sets a parametric initial state, 'params' parameter values, 'guess' the starting point: a
    Solution of any backend, a state trajectory (a callable of t, or of tau in [0, 1] with
    guess_in='tau', or an array on the grid) or a dict by variable name with 'T' for the
    final time (see nmpc.transcription.guess); 'options' solver options ('max_iter',
    'ipopt.tol', ...), 'compiled' compiles the NLP functions. 'refine' (a tolerance or a
    MeshRefinement) refines the mesh until the local error estimate of every interval is
    below it (nmpc.transcription.refine). A failed solve returns a Solution with 'success'
    False and the solver's status; where the start point is not finite-valued or the solver
    met invalid numbers, 'message' names the first offender (nmpc.transcription.diagnose).
    """
    if not isinstance(ocp, OCP):
        raise TypeError(f"solve expects an OCP, got {type(ocp).__name__}")
    check_solve_arguments(x0, params, t0, guess, guess_in)
    initial_state_argument(ocp, x0)
    flag(compiled, "compiled")
    rule = None if refine is None else as_refinement(refine)
    config = dict(solver=solver, options=options, compiled=compiled, verbose=verbose)

    def solve_on(tr, start_guess) -> Solution:
        prepared = OCPSolver(ocp, tr, **config)
        return prepared.solve(x0=x0, params=params, guess=start_guess, t0=t0, guess_in=guess_in)

    if rule is None:
        return solve_on(
            get_method(method, **({"N": N} if N is not None else {}), **method_options), guess
        )
    tr = get_method(method, **({"N": N} if N is not None else {}), **method_options)
    return refine_mesh(rule, tr, lambda m, g: solve_on(m, guess if g is None else g))
