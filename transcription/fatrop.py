"""Fatrop (CasADi's 'fatrop' plugin): an interior-point method that exploits the stages.

The NLP is passed with its stage structure stated explicitly ('structure_detection' manual,
the per-stage dimensions N, nx, nu, ng of 'layout.stage_layout'), so a layout Fatrop cannot
take is a LayoutError before Fatrop sees it.
"""

from __future__ import annotations

import ctypes
import functools
import os
import re

import casadi as ca

from .layout import StageLayout, stage_layout
from .solvers import Solver, register_solver, unified_outcome

#: Fatrop's IpSolverReturnFlag, in order, with the outcome of each
_FLAGS = [
    ("Success", "success"),
    ("MaxIterExceeded", "max_iter"),
    ("StopAtTinyStep", "error"),
    ("StopAtAcceptablePoint", "acceptable"),
    ("LocalInfeasibility", "infeasible"),
    ("FeasiblePointFound", "success"),
    ("DivergingIterates", "error"),
    ("ErrorInStepComputation", "error"),
    ("InvalidOption", "error"),
    ("InternalError", "error"),
    ("Unknown", "error"),
]
_TYPES = {0: "float", 1: "int", 2: "bool", 3: "str"}


@functools.cache
def _fatrop_library() -> ctypes.CDLL | None:
    """The libfatrop shipped with CasADi (None if it cannot be opened)."""
    path = os.path.join(os.path.dirname(ca.__file__), "libfatrop.so")
    try:
        lib = ctypes.CDLL(path)
        lib.fatrop_ocp_c_option_type.argtypes = [ctypes.c_char_p]
        lib.fatrop_ocp_c_option_type.restype = ctypes.c_int
    except (OSError, AttributeError):
        return None
    return lib


def fatrop_option_type(name: str) -> str | None:
    """The type of Fatrop's option 'name' as Fatrop itself reports it (None: unknown)."""
    lib = _fatrop_library()
    if lib is None:
        return "any"
    return _TYPES.get(lib.fatrop_ocp_c_option_type(name.encode()))


@functools.cache
def fatrop_options() -> dict[str, str]:
    """All of Fatrop's options: the identifiers in its library that Fatrop reports a type
    for (names stored next to each other are split by trying their substrings)."""
    lib = _fatrop_library()
    if lib is None:
        return {}
    with open(lib._name, "rb") as fh:
        words = set(re.findall(rb"[a-z][a-z0-9_]{2,60}", fh.read()))
    names = {w[i:j] for w in words for i in range(len(w)) for j in range(i + 3, len(w) + 1)}
    found = {n.decode(): fatrop_option_type(n.decode()) for n in names}
    return dict(sorted((k, v) for k, v in found.items() if v is not None))


@register_solver("fatrop")
class Fatrop(Solver):
    """Fatrop, the structure-exploiting interior-point method (multiple shooting and
    collocation with a fixed horizon)."""

    plugin = "fatrop"
    native = "fatrop"

    @classmethod
    def native_option_types(cls) -> dict[str, str]:
        return fatrop_options()

    @classmethod
    def native_option_type(cls, name: str) -> str | None:
        return fatrop_option_type(name)

    def check_casadi_option(self, key: str, value):
        if key in ("structure_detection", "N", "nx", "nu", "ng", "equality"):
            raise ValueError(
                f"fatrop option {key!r} is set from the transcription's stages; leave it out"
            )
        return value

    def quiet_options(self, verbose: bool) -> dict:
        return {"print_time": False, "fatrop": {} if verbose else {"print_level": 0}}

    def warm_start_options(self) -> dict:
        """Fatrop starts from the given primal point (its multipliers are its own): a small
        initial barrier parameter and bound push keep it there."""
        return {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}

    def layout(self, nlp) -> StageLayout:
        return stage_layout(nlp, "fatrop")

    def add_structure(self, options: dict, layout: StageLayout | None) -> dict:
        structure = {"structure_detection": "manual", "N": layout.N}
        return {**options, **structure, "nx": layout.nx, "nu": layout.nu, "ng": layout.ng}

    def outcome(self, stats: dict) -> tuple[str, str]:
        flag = stats.get("return_status")
        if isinstance(flag, int) and 0 <= flag < len(_FLAGS):
            return _FLAGS[flag][1], _FLAGS[flag][0]
        return unified_outcome(stats), str(flag)
