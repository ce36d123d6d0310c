"""Argument checks for the public entry points, shared by every layer.

Each check returns the value in its working form (an int, a float, a float array) or raises
a TypeError (wrong kind of value) or a ValueError (right kind, wrong value) whose message
names the argument, says what was expected and shows what was given. Booleans are not
numbers here: True is refused where an integer or a float is expected.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Iterable

import numpy as np

#: the longest repr of a given value that a message shows
_SHOWN = 60


def given(value) -> str:
    """The repr of 'value' for a message, cut to a readable length."""
    text = repr(value)
    return text if len(text) <= _SHOWN else text[: _SHOWN - 3] + "..."


def is_bool(value) -> bool:
    return isinstance(value, (bool, np.bool_))


def is_integer(value) -> bool:
    """An integral number (int, a NumPy integer), not a boolean."""
    return isinstance(value, numbers.Integral) and not is_bool(value)


def is_real(value) -> bool:
    """A real number (int, float, a NumPy scalar, a Fraction), not a boolean."""
    return isinstance(value, numbers.Real) and not is_bool(value)


def integer(value, name: str, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer in [minimum, maximum]; 2.0 and True are refused."""
    if not is_integer(value):
        raise TypeError(f"{name} must be an integer, got {given(value)}")
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        kind = {0: "a non-negative integer", 1: "a positive integer"}.get(minimum)
        if kind is None or maximum is not None:
            kind = f"an integer {_range(minimum, maximum)}"
        raise ValueError(f"{name} must be {kind}, got {value}")
    return int(value)


def real(
    value,
    name: str,
    minimum: float | None = None,
    maximum: float | None = None,
    *,
    strict: bool = False,
    finite: bool = True,
) -> float:
    """A real number in [minimum, maximum] ((minimum, maximum] if 'strict'); NaN is always
    refused, inf unless finite is False."""
    if not is_real(value):
        raise TypeError(f"{name} must be a number, got {given(value)}")
    v = float(value)
    low = minimum is not None and (v <= minimum if strict else v < minimum)
    if math.isnan(v) or (finite and math.isinf(v)) or low or (maximum is not None and v > maximum):
        kind = "a finite number" if finite else "a number"
        if minimum == 0 and maximum is None:
            kind = f"{'a positive' if strict else 'a non-negative'}{kind[1:]}"
        elif minimum is not None or maximum is not None:
            kind = f"{kind} {_range(minimum, maximum, strict)}"
        raise ValueError(f"{name} must be {kind}, got {v}")
    return v


def positive(value, name: str, *, finite: bool = True) -> float:
    """A number > 0 (finite unless 'finite' is False)."""
    return real(value, name, 0.0, strict=True, finite=finite)


def nonnegative(value, name: str) -> float:
    """A finite number >= 0."""
    return real(value, name, 0.0)


def optional(check, value, name: str, *args, **kwargs):
    """None, or 'value' through 'check'."""
    return None if value is None else check(value, name, *args, **kwargs)


def flag(value, name: str) -> bool:
    """True or False (NumPy's too); 1, 0 and strings are refused."""
    if not is_bool(value):
        raise TypeError(f"{name} must be True or False, got {given(value)}")
    return bool(value)


def text(value, name: str) -> str:
    """A string."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, got {given(value)}")
    return value


def closest(name: str, valid: Iterable[str]) -> str:
    """'; did you mean 'a', 'b'?' for the valid names closest to 'name' ('' if none is)."""
    close = difflib.get_close_matches(str(name), list(valid), n=3, cutoff=0.6)
    return f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""


def choice(value, name: str, options: Iterable):
    """One of 'options'; a wrong string gets the closest valid ones suggested."""
    options = list(options)
    if value not in options:
        hint = closest(value, [o for o in options if isinstance(o, str)])
        raise ValueError(
            f"{name} must be one of {', '.join(repr(o) for o in options)}, got {given(value)}{hint}"
        )
    return value


def array(value, name: str) -> np.ndarray:
    """A float array from numbers (a scalar, a sequence, an array, a CasADi DM); strings,
    booleans, complex numbers and other objects are a TypeError."""
    if isinstance(value, (str, bytes)) or is_bool(value):
        raise TypeError(f"{name} must be numbers, got {given(value)}")
    if isinstance(value, (list, tuple)) and any(map(is_bool, np.ravel(np.array(value, object)))):
        raise TypeError(f"{name} must be numbers, not booleans, got {given(value)}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, RuntimeError):  # a ragged sequence, a symbolic value
        raise TypeError(f"{name} must be numbers, got {given(value)}") from None
    if arr.dtype.kind == "O":
        if any(is_bool(v) or not is_real(v) for v in arr.ravel()):
            raise TypeError(f"{name} must be numbers, got {given(value)}")
        arr = arr.astype(float)
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be numbers, got {given(value)}")
    return arr.astype(float)


def vector(
    value,
    name: str,
    size: int | None = None,
    *,
    finite: bool = True,
    broadcast: bool = False,
) -> np.ndarray:
    """A float vector of 'size' entries (any length if None; a scalar is repeated if
    'broadcast'); NaN is always refused, inf unless finite is False."""
    arr = array(value, name).ravel()
    if broadcast and arr.size == 1 and size is not None:
        arr = np.full(size, arr[0])
    if size is not None and arr.size != size:
        raise ValueError(f"{name} must have {size} entries, got {arr.size}")
    bad = np.isnan(arr) | (np.isinf(arr) if finite else False)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        kind = "finite numbers" if finite else "numbers or inf"
        what = "NaN" if np.isnan(arr[i]) else str(arr[i])
        raise ValueError(
            f"{name} contains {what} at entry {i}, expected {kind}: {given(arr.tolist())}"
        )
    return arr


def finite_vector(value, name: str, size: int | None = None) -> np.ndarray:
    """A vector of finite numbers with 'size' entries."""
    return vector(value, name, size)


def bounds(lb, ub, name: str, size: int, default: tuple[float, float] = (-np.inf, np.inf)):
    """(lb, ub) as vectors of 'size' entries (a scalar or None broadcast, None the default)
    with lb <= ub, lb < inf and ub > -inf, so that some value satisfies them."""
    lo, hi = (
        np.full(size, d)
        if v is None
        else vector(v, f"{name} {w}", size, finite=False, broadcast=True)
        for v, d, w in ((lb, default[0], "lb"), (ub, default[1], "ub"))
    )
    for what, arr, wrong in ((f"{name} lb", lo, np.inf), (f"{name} ub", hi, -np.inf)):
        bad = np.flatnonzero(arr == wrong)
        if bad.size:
            raise ValueError(
                f"{what} must not be {wrong} (no value satisfies it), got {wrong} at entry "
                f"{int(bad[0])}"
            )
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"infeasible bounds on {name}[{i}]: lb = {lo[i]} > ub = {hi[i]}")
    return lo, hi


def _range(minimum, maximum, strict: bool = False) -> str:
    if minimum is not None and maximum is not None:
        return f"in {'(' if strict else '['}{minimum}, {maximum}]"
    if minimum is not None:
        return f"{'>' if strict else '>='} {minimum}"
    return f"<= {maximum}"
