"""A CasADi Function evaluated in place on NumPy arrays, without converting anything.

CasADi's FunctionBuffer binds a function's inputs and outputs to memory once; a call then
only runs the function. Each input and output is a NumPy array over the matrix's column-major
data: shape (n,) for an n x 1 matrix, else (columns, rows), the transpose of the matrix.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


class BufferedFunction:
    """'fn' bound to arrays: write 'inputs[name]' in place, call, read 'outputs[name]'.

    'arrays' may supply some of the arrays by name (shared between several functions).
    """

    def __init__(self, fn: ca.Function, arrays: dict[str, np.ndarray] | None = None) -> None:
        self.function = fn
        arrays = {} if arrays is None else arrays
        self.inputs = {n: arrays.get(n, _array(fn.size_in(i))) for i, n in enumerate(fn.name_in())}
        self.outputs = {
            n: arrays.get(n, _array(fn.size_out(i))) for i, n in enumerate(fn.name_out())
        }
        self._buffer, self._trigger = fn.buffer()
        for i, a in enumerate(self.inputs.values()):
            self._buffer.set_arg(i, memoryview(_checked(a, fn.nnz_in(i))))
        for i, a in enumerate(self.outputs.values()):
            self._buffer.set_res(i, memoryview(_checked(a, fn.nnz_out(i))))
        #: the evaluation itself, without a Python frame in between (for hot loops)
        self.run = self._trigger

    def __call__(self) -> None:
        """Evaluate: the outputs are overwritten (a RuntimeError if the function failed)."""
        self._trigger()

    def stats(self) -> dict:
        """The function's statistics of the last call."""
        return self._buffer.stats()

    def ret(self) -> int:
        """The return code of the last call (0: success)."""
        return self._buffer.ret()


def _array(size: tuple[int, int]) -> np.ndarray:
    rows, cols = size
    return np.zeros(rows) if cols == 1 else np.zeros((cols, rows))


def _checked(a: np.ndarray, nnz: int) -> np.ndarray:
    if a.dtype != np.float64 or not a.flags.c_contiguous or a.size != nnz:
        raise ValueError(f"a buffer must be a contiguous float array of {nnz} entries")
    return a.reshape(-1)
