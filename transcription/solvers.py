"""The solver layer: NLP solvers as plugins behind one interface and one result type.

A plugin subclasses 'Solver' (the CasADi nlpsol plugin it wraps, the name of its own option
dictionary, how its statuses map onto OUTCOMES) and registers with '@register_solver("name")';
it is then selectable like a transcription: by that name, its class, an instance, or a spec
'name:key=value,...'. Options are checked against the plugin's option list (CasADi's nlpsol
options with their types, and the plugin's own) when the solver is created, before anything
is built. 'Solver.prepare(nlp)' builds it on one NLP ('nlpsolver.NLPSolver').
"""

from __future__ import annotations

import contextlib
import functools
import io
import re
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import TYPE_CHECKING, ClassVar

import casadi as ca
import numpy as np

from nmpc.ocp.validate import (
    closest,
    given,
    integer,
    is_bool,
    is_integer,
    is_real,
    optional,
    positive,
)

from .base import parse_spec, registered

if TYPE_CHECKING:
    from .layout import StageLayout
    from .nlp import NLP
    from .nlpsolver import NLPSolver

#: What a solve ended in, the same for every solver; the first two count as success.
OUTCOMES = (
    "success",
    "acceptable",
    "max_iter",
    "max_time",
    "infeasible",
    "invalid_number",
    "error",
)

#: CasADi's unified return status, for statuses a plugin does not name itself.
UNIFIED_OUTCOMES = {
    "SOLVER_RET_SUCCESS": "success",
    "SOLVER_RET_LIMITED": "max_iter",
    "SOLVER_RET_NAN": "invalid_number",
    "SOLVER_RET_INFEASIBLE": "infeasible",
}

SOLVERS: dict[str, type[Solver]] = {}
_OPTION_TYPES: dict[str, dict[str, str]] = {}


def register_solver(name: str):
    """Class decorator: make a solver selectable as solver=name."""
    return registered(SOLVERS, "solver", name)


def get_solver(solver: str | Solver | type[Solver] = "ipopt", **options) -> Solver:
    """Resolve a name (optionally 'name:key=value,...'), class or instance into an instance;
    'options' are added to (and override) the spec's or the instance's."""
    if isinstance(solver, Solver):
        return solver.replace(**options) if options else solver
    if isinstance(solver, type) and issubclass(solver, Solver):
        return solver(**options)
    if isinstance(solver, str):
        name, spec_options = parse_spec(solver)
        if name not in SOLVERS:
            raise ValueError(f"unknown solver {name!r}; choose from {sorted(SOLVERS)}")
        return SOLVERS[name](**{**spec_options, **options})
    raise TypeError(f"solver must be a name, a Solver class or instance, got {solver!r}")


def parse_solver_options(items: list[str], solvers: list[str] | None = None) -> dict:
    """Command-line options ['max_iter=50', 'mu_strategy=adaptive'] -> {'max_iter': 50, ...},
    each value parsed into the type its option has in the first of 'solvers' (specs, default
    ipopt) that takes it: int, float, bool (true/false, 1/0) or str as written. A name none
    of them takes is a ValueError that suggests the closest valid names."""
    classes = [type(get_solver(s)) for s in (solvers or ["ipopt"])]
    options = {}
    for item in items:
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not key:
            raise ValueError(f"--solver-option {item!r} is not KEY=VALUE")
        kind = next((k for c in classes if (k := c.option_type(key)) is not None), None)
        if kind is None:
            names = {n for c in classes for n in {**c.option_types(), **c.native_option_types()}}
            raise ValueError(
                f"--solver-option {item!r}: {', '.join(c.name for c in classes)} "
                f"{'has' if len(classes) == 1 else 'have'} no option {key!r}"
                f"{closest(key, sorted(names))}"
            )
        try:
            options[key] = option_from_text(key, value, kind)
        except ValueError as err:
            raise ValueError(f"--solver-option {item!r}: {err}") from None
    return options


def option_from_text(name: str, value: str, kind: str):
    """'value' as the option type 'kind' ('int', 'float', 'bool', 'str...'; any other type
    as a Python literal, else the string itself), or a ValueError naming the option."""
    base = kind.split(":")[0]
    try:
        if base == "int":
            return int(value)
        if base == "float":
            return float(value)
        if base == "bool":
            words = {"true": True, "false": False, "1": True, "0": False}
            return words[value.lower()]
    except (ValueError, KeyError):
        raise ValueError(f"solver option {name!r} must be {base}, got {value!r}") from None
    if base == "str":
        return value
    return parse_spec(f"x:{name}={value}")[1][name]


class SolveResult:
    """What one solve returned, for every solver alike.

    'success' and 'solve_time' (the wall time of the solver call itself) are known at once.
    The solution 'w', the objective 'f', the constraint values 'g', the multipliers 'lam_x'
    and 'lam_g' (CasADi's sign convention), the parameters 'p' it was solved for, the
    'outcome' (one of OUTCOMES), the solver's own 'status', its whole 'message' (the full
    error text when the solver raised), 'iterations' and 'stats' are read from the solver
    when first asked for (at the latest before its next solve). 'fallback' and 'timings'
    are set by solvers with a safeguard or phases of their own (rti).
    """

    LAZY = ("w", "f", "g", "lam_x", "lam_g", "p", "outcome", "status", "message", "iterations")
    #: whether a solver's own safeguard replaced its step by a converged solve (rti)
    fallback = False
    #: the times of a solver's phases, e.g. {'prepare_time': ..., 'feedback_time': ...}
    timings: dict | None = None

    def __init__(
        self, success: bool, solve_time: float, fill: Callable[[], dict] | None = None, **fields
    ) -> None:
        self.success, self.solve_time, self._fill = success, solve_time, fill
        if fields:
            self.__dict__.update(fields)

    def __getattr__(self, name: str):
        if (name in SolveResult.LAZY or name == "stats") and self.__dict__.get("_fill"):
            self.settle()
            return getattr(self, name)
        raise AttributeError(f"SolveResult has no field {name!r}")

    def settle(self) -> None:
        """Read the deferred fields now (the solver is about to be called again)."""
        fill, self._fill = self._fill, None
        if fill is not None:
            for name, value in fill().items():
                self.__dict__.setdefault(name, value)

    def __repr__(self) -> str:
        return (
            f"SolveResult(f={self.f!r}, success={self.success}, outcome={self.outcome!r}, "
            f"status={self.status!r}, iterations={self.iterations})"
        )


# -- option lists --------------------------------------------------------------------------
_CASADI_TYPES = {
    "OT_BOOL": "bool",
    "OT_INT": "int",
    "OT_DOUBLE": "float",
    "OT_STRING": "str",
    "OT_DICT": "dict",
    "OT_FUNCTION": "Function",
    "OT_INTVECTOR": "list",
    "OT_DOUBLEVECTOR": "list",
    "OT_BOOLVECTOR": "list",
    "OT_STRINGVECTOR": "list",
    "OT_INTVECTORVECTOR": "list",
}


_CHECKS: dict[str, Callable[[object], bool]] = {
    "bool": is_bool,
    "int": is_integer,
    "float": is_real,
    "str": lambda v: isinstance(v, str),
    "dict": lambda v: isinstance(v, dict),
    "Function": lambda v: isinstance(v, ca.Function),
    "list": lambda v: isinstance(v, (list, tuple, np.ndarray)),
}


def printed_options(function: ca.Function) -> dict[str, str]:
    """Every option of a CasADi function with its type, as its print_options() lists them."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        function.print_options()
    pattern = r'^> "(\w+)"\s+\[(OT_\w+)\]'
    return {
        m[1]: _CASADI_TYPES.get(m[2], "any") for m in re.finditer(pattern, buf.getvalue(), re.M)
    }


def nlpsol_option_types(plugin: str, probe: dict) -> dict[str, str]:
    """The options CasADi's nlpsol 'plugin' takes (its own and every nlpsol's) with their
    types, read from a one-variable instance built with the 'probe' options."""
    x = ca.SX.sym("x")
    with contextlib.redirect_stdout(io.StringIO()):
        solver = ca.nlpsol("options", plugin, {"x": x, "f": x**2}, {"print_time": False, **probe})
    return printed_options(solver)


@functools.cache
def conic_option_types(plugin: str) -> dict[str, str]:
    """The options of CasADi's QP solver 'plugin' with their types: every QP solver's
    (read from a one-variable qrqp instance) and the plugin's own."""
    x = ca.SX.sym("x")
    with contextlib.redirect_stdout(io.StringIO()):
        qp = ca.qpsol("options", "qrqp", {"x": x, "f": x**2}, {"print_time": False})
    types = {k: v for k, v in printed_options(qp).items() if k not in ca.conic_options("qrqp")}
    for name in ca.conic_options(plugin):
        types[name] = _CASADI_TYPES.get(ca.conic_option_type(plugin, name), "any")
    return types


def check_option(name: str, value, types: dict[str, str], owner: str) -> None:
    """A ValueError for an unknown 'name' (suggesting the closest valid names), a TypeError
    for a value of the wrong type."""
    if name not in types:
        raise ValueError(
            f"{owner} has no option {name!r}{closest(name, types)} (list them with "
            "Solver.option_types())"
        )
    kind = types[name]
    check = _CHECKS.get(kind.split(":")[0])
    if check is not None and not check(value):
        raise TypeError(f"{owner} option {name!r} must be {kind}, got {given(value)}")
    choices = kind.partition(":")[2]
    if choices and value not in choices.split("|"):
        raise ValueError(
            f"{owner} option {name!r} must be one of {choices.split('|')}, got "
            f"{given(value)}{closest(value, choices.split('|'))}"
        )


def check_limits(max_iter, max_time) -> None:
    """max_iter a non-negative integer and max_time a positive finite number of seconds
    (each or None), else a TypeError or ValueError naming the argument."""
    optional(integer, max_iter, "max_iter", minimum=0)
    optional(positive, max_time, "max_time")


# -- the plugin interface --------------------------------------------------------------------
class Solver(ABC):
    """An NLP solver plugin with its options.

    Option names are CasADi's nlpsol options of the plugin ('expand', 'max_iter' for SQP)
    or the plugin's own (bare, 'max_iter' for Ipopt, or prefixed, 'ipopt.max_iter'); a bare
    name CasADi takes is CasADi's. Types are ''int'', ''float'', ''bool'', ''str''
    (''str:a|b'' lists the valid values), ''dict'', ''list'' or ''Function''.
    """

    name: ClassVar[str] = ""
    #: the CasADi nlpsol plugin
    plugin: ClassVar[str]
    #: the key of the plugin's own options in CasADi's option dictionary ('ipopt'), if any
    native: ClassVar[str | None] = None
    #: CasADi options the one-variable probe instance needs to be built
    probe: ClassVar[dict] = {}
    #: whether 'limit_options' takes a wall-time limit (max_time)
    wall_time_limit: ClassVar[bool] = False

    def __init__(self, **options) -> None:
        self.options = dict(options)
        self.split_options(self.options)

    def replace(self, **options) -> Solver:
        """A copy with some options added or changed."""
        return type(self)(**{**self.options, **options})

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"{type(self).__name__}({opts})"

    def __eq__(self, other) -> bool:
        return type(self) is type(other) and self.options == other.options

    __hash__ = None

    # -- options -------------------------------------------------------------------------
    @classmethod
    def casadi_option_types(cls) -> dict[str, str]:
        """CasADi's nlpsol options for this plugin, with their types."""
        if cls.plugin not in _OPTION_TYPES:
            _OPTION_TYPES[cls.plugin] = nlpsol_option_types(cls.plugin, cls.probe)
        types = dict(_OPTION_TYPES[cls.plugin])
        if cls.native is not None:
            types.pop(cls.native, None)
        return types

    @classmethod
    def native_option_types(cls) -> dict[str, str]:
        """The plugin's own options with their types (none by default)."""
        return {}

    @classmethod
    def native_option_type(cls, name: str) -> str | None:
        """The type of one of the plugin's own options, None if it has no such option."""
        return cls.native_option_types().get(name)

    @classmethod
    def option_type(cls, name: str) -> str | None:
        """The type of the option 'name' (CasADi's, or the plugin's bare or prefixed), None
        if the solver has no such option."""
        kind = cls.casadi_option_types().get(name)
        if kind is None and cls.native is not None:
            kind = cls.native_option_type(name.removeprefix(f"{cls.native}."))
        return kind

    @classmethod
    def option_types(cls) -> dict[str, str]:
        """Every valid option: CasADi's by name and the plugin's own as 'native.name'."""
        types = cls.casadi_option_types()
        if cls.native is not None:
            types.update({f"{cls.native}.{k}": v for k, v in cls.native_option_types().items()})
        return types

    def split_options(self, options: dict) -> tuple[dict, dict]:
        """(CasADi options, the plugin's own options), each checked by name and type."""
        casadi_types = self.casadi_option_types()
        top, native = {}, {}
        owner = self.name or type(self).__name__
        for key, value in options.items():
            if not isinstance(key, str):
                raise TypeError(f"solver option names are strings, got {key!r}")
            if self.native is not None and key == self.native and isinstance(value, dict):
                for k, v in value.items():
                    self._check_native(k, v, owner)
                    native[k] = v
                continue
            prefix = f"{self.native}." if self.native else None
            if prefix and key.startswith(prefix):
                self._check_native(key[len(prefix) :], value, owner)
                native[key[len(prefix) :]] = value
            elif key in casadi_types:
                check_option(key, value, casadi_types, owner)
                top[key] = self.check_casadi_option(key, value)
            elif self.native is not None and self.native_option_type(key) is not None:
                self._check_native(key, value, owner)
                native[key] = value
            else:  # unknown: suggest among every name this solver takes, bare or prefixed
                names = {**self.option_types(), **self.native_option_types()}
                check_option(key, value, names, owner)
        return top, native

    def check_casadi_option(self, key: str, value):
        """Hook for plugins that check a CasADi option further (default: accept)."""
        return value

    def _check_native(self, key: str, value, owner: str) -> None:
        kind = self.native_option_type(key)
        types = {key: kind} if kind is not None else self.native_option_types()
        check_option(key, value, types, f"{owner} ({self.native})")
        self.check_native_value(key, value, f"{owner} ({self.native})")

    def check_native_value(self, key: str, value, owner: str) -> None:  # noqa: B027 - optional
        """Hook for plugins that know the valid values of their own options (default: any
        value of the right type)."""

    # -- what a plugin states ------------------------------------------------------------
    def quiet_options(self, verbose: bool) -> dict:
        """The options that keep CasADi and the plugin quiet (or verbose)."""
        return {"print_time": False}

    def warm_start_options(self) -> dict:
        """Options for a solve that starts from a shifted primal-dual solution (none)."""
        return {}

    def warm_variant(self) -> dict:
        """The warm-start options the user did not set: what a warm solve adds."""
        top, native = self.split_options(self.options)
        return {k: v for k, v in self.warm_start_options().items() if k not in {**top, **native}}

    def unstructured(self) -> Solver:
        """This solver for a problem whose stage structure 'layout' cannot take (a soft
        twin's slacks): itself by default."""
        return self

    def with_deadline(self, seconds: float) -> Solver:
        """This solver with each solve held to 'seconds' where it cannot be capped by
        'limit_options' (default: itself; 'rti' caps its converged fallback)."""
        return self

    def limit_options(self, max_iter: int | None, max_time: float | None) -> dict:
        """Options that cap one solve at 'max_iter' iterations and 'max_time' seconds."""
        check_limits(max_iter, max_time)
        if max_time is not None:
            raise ValueError(f"the {self.name} solver has no wall-time limit (max_time)")
        return {} if max_iter is None else {"max_iter": int(max_iter)}

    def layout(self, nlp: NLP) -> StageLayout | None:
        """The stage structure the plugin needs (None: it takes the NLP as it is)."""
        return None

    def add_structure(self, options: dict, layout: StageLayout | None) -> dict:
        """'options' with the stage structure passed on (unchanged by default)."""
        return options

    def shared_functions(self) -> dict[str, str]:
        """CasADi options through which a second instance on the same NLP can reuse the
        first one's derivative functions: option name -> function name (none by default)."""
        return {}

    def codegen_key(self, top: dict, native: dict) -> dict:
        """The options that change the functions the plugin generates code for."""
        quiet = {"print_time", "record_time", "verbose", "error_on_fail"}
        return {k: v for k, v in top.items() if k not in quiet}

    @abstractmethod
    def outcome(self, stats: dict) -> tuple[str, str]:
        """(one of OUTCOMES, the solver's own status) from its statistics."""

    def nlpsol_options(
        self, options: dict, verbose: bool = False, layout: StageLayout | None = None
    ) -> dict:
        """The CasADi option dictionary: quiet defaults (and error_on_fail, so a successful
        solve needs no statistics), then 'options' (split and checked), the plugin's own
        options nested under its key, the stage structure."""
        top, native = self.split_options(options)
        base = {**self.quiet_options(verbose), "error_on_fail": True}
        if self.native is not None:
            base[self.native] = {**base.get(self.native, {}), **native}
        return self.add_structure({**base, **top}, layout)

    def prepare(
        self,
        nlp: NLP,
        *,
        compiled: bool = False,
        verbose: bool = False,
        variants: dict[str, dict] | None = None,
    ) -> NLPSolver:
        """This solver built on 'nlp': one CasADi instance per distinct option set of
        'variants' (name -> options added to the solver's; default one, 'cold'), as the
        'prepared_class' (NLPSolver unless the solver brings its own)."""
        return self.prepared_class()(
            self, nlp, compiled=compiled, verbose=verbose, variants=variants
        )

    @classmethod
    def prepared_class(cls) -> type[NLPSolver]:
        """The class of the prepared solver ('prepare')."""
        from .nlpsolver import NLPSolver

        return NLPSolver


def unified_outcome(stats: dict) -> str:
    """The outcome from CasADi's unified return status (error when it says nothing)."""
    return UNIFIED_OUTCOMES.get(str(stats.get("unified_return_status")), "error")
