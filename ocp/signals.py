"""Time signals for references: a function of time or a sampled trajectory."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .validate import array, vector


class Signal:
    """r(t) as a vector of ``size``; ``signal(times)`` returns shape (len(times), size)."""

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], size: int) -> None:
        self.fn = fn
        self.size = size

    def __call__(self, times: np.ndarray) -> np.ndarray:
        times = np.atleast_1d(np.asarray(times, dtype=float))
        out = np.asarray(self.fn(times), dtype=float)
        if out.shape != (len(times), self.size):
            raise ValueError(
                f"reference signal returned shape {out.shape}, expected {(len(times), self.size)}"
            )
        if not np.isfinite(out).all():
            raise ValueError("reference signal returned NaN or inf")
        return out


def sampled(times, values) -> Signal:
    """Linear interpolation of samples ``values[i]`` at ``times[i]`` (held beyond the ends)."""
    ts = vector(times, "sampled reference times")
    vs = array(values, "sampled reference values")
    vs = vs.reshape(len(ts), -1) if vs.ndim != 2 and vs.size % max(ts.size, 1) == 0 else vs
    if vs.ndim != 2 or vs.shape[0] != ts.size:
        raise ValueError(
            f"sampled reference: {ts.size} times but values of shape {vs.shape}; give "
            f"({ts.size},) or ({ts.size}, n) values"
        )
    if not np.isfinite(vs).all():
        raise ValueError("sampled reference values contain NaN or inf")
    if ts.size < 1 or np.any(np.diff(ts) <= 0):
        raise ValueError("sampled reference: times must be strictly increasing")

    def fn(t: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(t, ts, vs[:, j]) for j in range(vs.shape[1])], axis=1)

    return Signal(fn, vs.shape[1])


def as_signal(signal, size: int | None = None) -> Signal:
    """Accept a ``Signal``, a ``(times, values)`` pair, a constant array or a callable of t."""
    if isinstance(signal, Signal):
        return signal
    if isinstance(signal, tuple) and len(signal) == 2:
        sig = sampled(*signal)
        if size is not None and sig.size != size:
            raise ValueError(f"sampled reference has size {sig.size}, declared size {size}")
        return sig
    if callable(signal):
        n = np.atleast_1d(np.asarray(signal(0.0), dtype=float)).size
        if size is not None and n != size:
            raise ValueError(f"reference signal has size {n}, declared size {size}")
        return Signal(lambda t: _call_vectorised(signal, t, n), n)
    const = vector(signal, "constant reference")
    if size is not None and const.size != size:
        raise ValueError(f"constant reference has {const.size} values, declared size {size}")
    return Signal(lambda t: np.tile(const, (len(t), 1)), const.size)


def _call_vectorised(fn: Callable, t: np.ndarray, n: int) -> np.ndarray:
    """Call ``fn`` on an array of times, or time by time if it does not broadcast."""
    if len(t) != n or n == 1:  # with len(t) == n the layout would be ambiguous
        try:
            out = np.asarray(fn(t), dtype=float)
            if out.shape == (len(t), n) or (n == 1 and out.shape == (len(t),)):
                return out.reshape(len(t), n)
            if out.shape == (n, len(t)):
                return out.T
        except (TypeError, ValueError):
            pass
    return np.stack([np.atleast_1d(np.asarray(fn(float(ti)), dtype=float)) for ti in t])
