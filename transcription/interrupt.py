"""Ctrl-C and SIGTERM as a 'KeyboardInterrupt', not as a failed solve or integration.

CasADi runs Python's signal handlers while a solver or an integrator works; the
KeyboardInterrupt that the default handler raises there is caught by the solver, and comes
back as a failed solve (Ipopt: 'NonIpopt_Exception_Thrown') or as a CVODES 'RuntimeError'
(CV_RHSFUNC_FAIL). Inside 'interruptible(...)' the handler also records the signal, so the
caller can tell such a failure from a real one: 'check()' raises 'Interrupted' once a signal
has arrived, and the solvers and the closed loop call it after each solve and step.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_pending: int | None = None  # the first signal received inside the outermost interruptible()
_depth = 0


class Interrupted(KeyboardInterrupt):
    """A run stopped by the signal 'signum'; 'exit_status' is 128 + signum (130 for SIGINT,
    143 for SIGTERM), the status a shell gives a process killed by it."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    def __reduce__(self):  # pickled by its number (from a worker process to its parent)
        return type(self), (self.signum,)

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def _handler(signum: int, frame: object) -> None:
    global _pending
    if _pending is None:
        _pending = signum
    raise Interrupted(signum)


@contextmanager
def interruptible(*signals: int) -> Iterator[None]:
    """Within the block, the 'signals' (default SIGINT) raise 'Interrupted' and are recorded
    for 'check()'; the previous handlers come back after it. A signal that is ignored
    (SIG_IGN, as in a benchmark worker) stays ignored; outside the main thread (where Python
    cannot set handlers) this does nothing."""
    global _depth, _pending
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signals = signals or (signal.SIGINT,)
    previous = {s: signal.getsignal(s) for s in signals}
    previous = {s: h for s, h in previous.items() if h is not signal.SIG_IGN}
    if _depth == 0:
        _pending = None
    _depth += 1
    try:
        for s in previous:
            signal.signal(s, _handler)
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        _depth -= 1
        if _depth == 0:
            _pending = None


def pending() -> int | None:
    """The signal received inside 'interruptible' (None if none)."""
    return _pending


def check() -> None:
    """Raise 'Interrupted' if a signal has arrived inside 'interruptible' (a solver or an
    integrator may have turned it into a failure)."""
    if _pending is not None:
        raise Interrupted(_pending)
