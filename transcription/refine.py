"""Automatic mesh refinement: split the intervals whose local error exceeds a tolerance.

Each pass estimates the local error e_k of every interval k of a Solution (by default
'interval_errors': the interval re-simulated accurately from its node state, against the
next node), splits every interval with e_k > tol into n_k = ceil((e_k / tol)^(1 / 4)) equal
parts (at least 2, at most 'max_split'; the exponent assumes a local error of order 4 or
more, and a pass that falls short is corrected by the next), the worst first while the
budget of 'max_intervals' lasts, and re-solves on the new non-uniform grid, warm-started
from the previous Solution. It stops when max_k e_k <= tol, when the budget or
'max_passes' is spent, or when a solve fails. The returned Solution's 'refinement' lists
every pass: the mesh, the estimates, the objective, the iterations and the status.
A refined grid is a fixed non-uniform grid: 'MPC(ocp, method, grid=sol.nlp.method.grid)'.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .simulate import interval_errors
from .solution import Solution


@dataclass(frozen=True)
class RefinementPass:
    """One pass: the normalised mesh, its local error estimates, and the solve on it."""

    grid: np.ndarray
    errors: np.ndarray
    objective: float
    iterations: int
    status: str

    @property
    def intervals(self) -> int:
        return self.grid.size - 1

    @property
    def max_error(self) -> float:
        return float(np.max(self.errors))

    def __str__(self) -> str:
        return (
            f"{self.intervals:5d} intervals  max error {self.max_error:.2e}  "
            f"J = {self.objective:.10g}  {self.iterations:4d} iterations  {self.status}"
        )


class MeshRefinement:
    """The rule: split where the estimate 'estimate(sol)' (one value per interval) > tol."""

    def __init__(
        self,
        tol: float,
        max_intervals: int = 400,
        max_passes: int = 12,
        max_split: int = 8,
        estimate: Callable[[Solution], np.ndarray] = interval_errors,
    ) -> None:
        if not (np.isfinite(tol) and tol > 0):
            raise ValueError(f"refine: the tolerance must be positive, got {tol!r}")
        for name, v in (("max_intervals", max_intervals), ("max_passes", max_passes)):
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise ValueError(f"refine: {name} must be a positive integer, got {v!r}")
        if not (isinstance(max_split, (int, np.integer)) and max_split >= 2):
            raise ValueError(f"refine: max_split must be an integer >= 2, got {max_split!r}")
        if not callable(estimate):
            raise TypeError("refine: estimate must be a function of a Solution")
        self.tol = float(tol)
        self.max_intervals = int(max_intervals)
        self.max_passes = int(max_passes)
        self.max_split = int(max_split)
        self.estimate = estimate

    def next_grid(self, grid: np.ndarray, errors: np.ndarray) -> np.ndarray | None:
        """The split mesh, or None if nothing exceeds tol or the budget is spent."""
        if errors.size != grid.size - 1:
            raise ValueError(f"refine: {errors.size} error estimates for {grid.size - 1} intervals")
        want = np.where(
            errors > self.tol,
            np.clip(np.ceil((errors / self.tol) ** 0.25), 2, self.max_split),
            1,
        ).astype(int)
        parts = np.ones_like(want)
        budget = self.max_intervals - (grid.size - 1)
        for k in np.argsort(-errors):
            if want[k] == 1 or budget <= 0:
                break
            parts[k] = min(want[k], 1 + budget)
            budget -= parts[k] - 1
        if np.all(parts == 1):
            return None
        pieces = [
            np.linspace(grid[k], grid[k + 1], parts[k] + 1)[:-1] for k in range(grid.size - 1)
        ]
        return np.append(np.concatenate(pieces), 1.0)


def as_refinement(refine) -> MeshRefinement:
    """A tolerance or a MeshRefinement (or an object with its interface)."""
    if isinstance(refine, bool) or refine is None:
        raise TypeError(f"refine must be a tolerance or a MeshRefinement, got {refine!r}")
    if isinstance(refine, (int, float, np.floating)):
        return MeshRefinement(float(refine))
    if hasattr(refine, "next_grid") and hasattr(refine, "estimate"):
        return refine
    raise TypeError(f"refine must be a tolerance or a MeshRefinement, got {refine!r}")


def refine_mesh(rule: MeshRefinement, method, solve_on: Callable) -> Solution:
    """Solve on ``method``'s grid, then refine by ``rule``; ``solve_on(method, guess)``
    solves once (guess None: the defaults)."""
    sol = solve_on(method, None)
    history = []
    for _ in range(rule.max_passes):
        errors = np.asarray(rule.estimate(sol), float) if sol.success else np.array([np.inf])
        grid = sol.nlp.method.grid
        history.append(RefinementPass(grid, errors, sol.objective, sol.iterations, sol.status))
        nxt = rule.next_grid(grid, errors) if sol.success else None
        if nxt is None:
            break
        sol = solve_on(sol.nlp.method.replace(grid=nxt), sol)
    else:
        errors = np.asarray(rule.estimate(sol), float) if sol.success else np.array([np.inf])
        history.append(
            RefinementPass(sol.nlp.method.grid, errors, sol.objective, sol.iterations, sol.status)
        )
    sol.refinement = history
    return sol
