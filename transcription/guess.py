"""Initial guesses for the NLP: the declared defaults, or a guess given at solve time.

Every form becomes a state trajectory x(tau), a control trajectory u(tau) and a final time
T, which fill the NLP's slots by their normalised time tau in [0, 1]: node and collocation
states, controls, polynomial coefficients (fitted to u(tau) by least squares) and the free
final time; slacks keep zero. The forms of 'guess':

- a Solution of any backend: its states, its control and its final time;
- a callable: the state trajectory, of time t = t0 + tau T (guess_in='t') or of tau
  (guess_in='tau');
- an array (N + 1, nx): the states at the grid nodes, interpolated linearly;
- a dict by declared variable name, each value a constant, a callable (as above) or an
  array on the grid ((N + 1, n) at the nodes, or (N, n) held on each interval), and 'T':
  the final time. Variables it does not name keep their defaults.

The defaults: the declared state guess, else the straight line from x0 to the final state
where the endpoint conditions pin it and x0 held elsewhere; the declared control guess;
the fixed horizon or the free time's guess. States and controls are clipped into their
bounds.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from nmpc.ocp.validate import array, choice, given, real

from .nlp import NLP
from .solution import Solution

Trajectory = Callable[[np.ndarray], np.ndarray]  # taus (m,) -> values (m, n)


def default_states(nlp: NLP, x0: np.ndarray | None, T: float) -> Trajectory:
    """x(tau): the declared guess (for the final time T), else the line from x0 to the
    pinned final state components (the others held at x0), else zero."""
    pr = nlp.prob
    if pr.x_guess is not None:
        return lambda taus: np.stack([pr.x_guess(float(tau), T) for tau in taus])
    start = x0 if x0 is not None else pr.x0
    start = np.clip(np.zeros(pr.nx), pr.x_lb, pr.x_ub) if start is None else start
    end = start if pr.x_final is None else np.where(np.isnan(pr.x_final), start, pr.x_final)
    return lambda taus: start + np.outer(taus, end - start)


def initial_guess(
    nlp: NLP,
    x0: np.ndarray | None = None,
    guess=None,
    guess_in: str = "t",
    t0: float | None = None,
) -> np.ndarray:
    """The NLP's starting point w0 (scaled) from the defaults and a solve-time ``guess``
    in any of the module's forms; callables take t = t0 + tau T or tau (``guess_in``)."""
    pr = nlp.prob
    check_guess(guess, guess_in)
    t0 = pr.t0 if t0 is None else real(t0, "t0")
    T = pr.T_guess
    if isinstance(guess, Solution):
        T = guess.T
    elif isinstance(guess, Mapping) and "T" in guess:
        T = _final_time(guess["T"], pr)
    xs = default_states(nlp, x0, T)
    us: Trajectory = lambda taus: np.tile(pr.u_guess, (len(taus), 1))  # noqa: E731
    if isinstance(guess, Solution):
        s0 = guess.t[0]
        xs = lambda taus: guess.state(s0 + taus * T).reshape(len(taus), -1)  # noqa: E731
        us = lambda taus: guess.control(s0 + taus * T).reshape(len(taus), -1)  # noqa: E731
    elif isinstance(guess, Mapping):
        xs, us = _by_variable(nlp, guess, xs, us, guess_in, t0, T)
    elif guess is not None:
        xs = _trajectory(nlp, guess, pr.nx, "x", "guess", guess_in, t0, T)
    return _fill(nlp, xs, us, T)


def check_guess(guess, guess_in: str = "t") -> None:
    """A TypeError or ValueError unless 'guess' has one of the module's forms (its shape is
    checked against the grid later) and 'guess_in' is 't' or 'tau'."""
    choice(guess_in, "guess_in", ("t", "tau"))
    if guess is None or isinstance(guess, (Solution, Mapping)) or callable(guess):
        return
    try:
        array(guess, "guess")
    except TypeError:
        raise TypeError(
            "guess must be a Solution, a callable of time, an array on the grid or a dict "
            f"by variable name, got {given(guess)}"
        ) from None


def _final_time(value, pr) -> float:
    T = real(value, "guess of T")
    if pr.free_final_time:
        if not (np.isfinite(T) and pr.time.lb <= T <= pr.time.ub):
            raise ValueError(f"guess of T = {T} outside its bounds [{pr.time.lb}, {pr.time.ub}]")
    elif T != float(pr.time):
        raise ValueError(f"guess of T = {T}, but the horizon is fixed at {float(pr.time)}")
    return T


def _by_variable(nlp: NLP, guess: Mapping, xs, us, guess_in, t0, T):
    """Override the default trajectories column by column from a dict of variables."""
    pr = nlp.prob
    blocks = {}
    for kind, parts in (("x", pr.state_variables), ("u", pr.control_variables)):
        offset = 0
        for name, size in parts:
            blocks[name] = (kind, slice(offset, offset + size))
            offset += size
    unknown = sorted(set(guess) - set(blocks) - {"T"})
    if unknown:
        raise ValueError(
            f"guess names {unknown}, which are not declared; it takes {sorted(blocks)} and 'T'"
        )
    given = {name: value for name, value in guess.items() if name != "T"}
    fns = {
        name: _trajectory(
            nlp,
            value,
            blocks[name][1].stop - blocks[name][1].start,
            blocks[name][0],
            f"guess of {name!r}",
            guess_in,
            t0,
            T,
        )
        for name, value in given.items()
    }

    def override(base: Trajectory, kind: str) -> Trajectory:
        mine = [(blocks[n][1], f) for n, f in fns.items() if blocks[n][0] == kind]
        if not mine:
            return base

        def traj(taus: np.ndarray) -> np.ndarray:
            out = np.array(base(taus), dtype=float)
            for cols, f in mine:
                out[:, cols] = f(taus)
            return out

        return traj

    return override(xs, "x"), override(us, "u")


def _trajectory(nlp: NLP, value, n: int, kind: str, what: str, guess_in, t0, T) -> Trajectory:
    """A constant, a callable of t or tau, or an array on the grid, as a function of taus."""
    grid = nlp.method.grid
    N = grid.size - 1
    if callable(value):

        def traj(taus: np.ndarray) -> np.ndarray:
            out = [value(tau if guess_in == "tau" else t0 + tau * T) for tau in taus]
            return _checked(np.asarray(out, dtype=float).reshape(len(taus), -1), n, what)

        return traj
    arr = array(value, what)
    if arr.ndim == 0 or (arr.ndim == 1 and arr.size == n):
        const = _checked(np.broadcast_to(arr, (1, n)), n, what)
        return lambda taus: np.tile(const, (len(taus), 1))
    if arr.ndim == 1 and n == 1:
        arr = arr[:, None]
    rows = arr.shape[0] if arr.ndim == 2 else -1
    if arr.ndim != 2 or arr.shape[1] != n or rows not in (N + 1, N) or (rows == N and kind == "x"):
        shapes = f"({N + 1}, {n})" + (f" or ({N}, {n})" if kind == "u" else "")
        raise ValueError(f"{what}: an array on the grid has shape {shapes}, got {arr.shape}")
    arr = _checked(arr, n, what)
    if rows == N:
        return lambda taus: arr[np.clip(np.searchsorted(grid, taus, side="right") - 1, 0, N - 1)]
    return lambda taus: np.stack([np.interp(taus, grid, arr[:, i]) for i in range(n)], axis=1)


def _checked(arr: np.ndarray, n: int, what: str) -> np.ndarray:
    if arr.shape[1] != n:
        raise ValueError(f"{what}: expected {n} values per time, got {arr.shape[1]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: contains NaN or inf")
    return arr


def _fill(nlp: NLP, xs: Trajectory, us: Trajectory, T: float) -> np.ndarray:
    """w0 with the state, control, coefficient and final-time slots set (scaled)."""
    pr = nlp.prob
    w = nlp.w0.copy()
    index, taus = nlp.state_slots
    if taus.size:
        unique, where = np.unique(taus, return_inverse=True)
        w[index] = np.clip(xs(unique), pr.x_lb, pr.x_ub)[where] / nlp.x_scale
    controls = [s for s in nlp.w_slots if s.kind == "u"]
    if controls:
        values = np.clip(us(np.array([s.tau for s in controls])), pr.u_lb, pr.u_ub)
        for s, v in zip(controls, values, strict=True):
            w[s.index] = v / nlp.u_scale
    coef = [s for s in nlp.w_slots if s.kind == "coef"]
    if coef:
        alpha = nlp.method.fit_coefficients(lambda taus: np.clip(us(taus), pr.u_lb, pr.u_ub))
        idx = np.concatenate([s.index for s in coef])
        w[idx] = alpha.ravel() / np.tile(nlp.u_scale, alpha.shape[0] * alpha.shape[1])
    if nlp.T_index is not None:
        w[nlp.T_index] = T / nlp.T_scale
    return w
