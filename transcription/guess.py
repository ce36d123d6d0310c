"""Initial guesses for the NLP from the OCP's declarations or from a previous Solution."""

from __future__ import annotations

import numpy as np

from .nlp import NLP


def state_guess(nlp: NLP, x0: np.ndarray | None):
    """x_guess(tau): the declared guess, else the straight line from x0 to a fixed final
    state, else x0 held, else zero; clipped into the state bounds."""
    pr = nlp.prob
    lo, hi = pr.x_lb, pr.x_ub
    if pr.x_guess is not None:
        T = pr.time.guess if pr.free_final_time else pr.time
        return lambda tau: np.clip(pr.x_guess(pr.t0 + tau * T), lo, hi)
    else:
        start = x0 if x0 is not None else pr.x0
        start = np.clip(np.zeros(pr.nx), lo, hi) if start is None else start
        end = pr.x_final if pr.x_final is not None else start
    return lambda tau: np.clip(start + (end - start) * np.asarray(tau)[..., None], lo, hi)


def initial_guess(nlp: NLP, x0: np.ndarray | None = None, guess=None) -> np.ndarray:
    """The NLP's starting point w0 (scaled), from defaults or a ``Solution``."""
    w = nlp.w0.copy()
    if guess is not None:
        return guess_from_solution(nlp, guess, w)
    index, taus = nlp.state_slots
    if taus.size:
        pr, xg = nlp.prob, state_guess(nlp, x0)
        if pr.x_guess is None:  # the straight line, for all slots at once
            w[index] = xg(taus) / nlp.x_scale
        else:
            unique = np.unique(taus)
            values = np.stack([xg(tau) for tau in unique])
            w[index] = values[np.searchsorted(unique, taus)] / nlp.x_scale
    return w


def guess_from_solution(nlp: NLP, sol, w: np.ndarray) -> np.ndarray:
    """Interpolate a Solution (of any backend) at this NLP's state, control and final-time
    slots; polynomial coefficients are fitted to its control; slacks keep their defaults."""
    T = sol.T
    t0 = sol.t[0]
    coef = [s for s in nlp.w_slots if s.kind == "coef"]
    if coef:
        alpha = nlp.method.fit_coefficients(lambda tau: sol.control(t0 + tau * T))
        idx = np.concatenate([s.index for s in coef])
        w[idx] = alpha.ravel() / np.tile(nlp.u_scale, alpha.shape[0] * alpha.shape[1])
    for s in nlp.w_slots:
        t = t0 + s.tau * T
        if s.kind == "x":
            w[s.index] = sol.state(t) / nlp.x_scale
        elif s.kind == "u":
            w[s.index] = sol.control(t) / nlp.u_scale
        elif s.kind == "T":
            w[s.index] = T / nlp.T_scale
    return w
