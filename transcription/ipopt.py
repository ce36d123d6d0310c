"""Ipopt (CasADi's 'ipopt' plugin): the default solver and the reference for the others."""

from __future__ import annotations

import functools
import os
import re
import tempfile

import casadi as ca

from .solvers import Solver, check_limits, register_solver, unified_outcome

#: Ipopt's return statuses by outcome (the rest come from CasADi's unified status)
_OUTCOMES = {
    "Solve_Succeeded": "success",
    "Feasible_Point_Found": "success",
    "Solved_To_Acceptable_Level": "acceptable",
    "Maximum_Iterations_Exceeded": "max_iter",
    "Maximum_WallTime_Exceeded": "max_time",
    "Maximum_CpuTime_Exceeded": "max_time",
    "Infeasible_Problem_Detected": "infeasible",
    "Restoration_Failed": "infeasible",
    "Invalid_Number_Detected": "invalid_number",
}


@functools.cache
def ipopt_documentation() -> str:
    """The documentation of every option that the Ipopt inside CasADi writes of itself
    (print_options_documentation, doxygen mode)."""
    x = ca.SX.sym("x")
    fd, path = tempfile.mkstemp(suffix=".txt", prefix="nmpc-ipopt-")
    os.close(fd)
    try:
        doc = {
            "print_options_documentation": "yes",
            "print_options_mode": "doxygen",
            "print_advanced_options": "yes",
            "output_file": path,
            "file_print_level": 5,
            "print_level": 0,
            "sb": "yes",
        }
        ca.nlpsol("doc", "ipopt", {"x": x, "f": x**2}, {"print_time": False, "ipopt": doc})
        with open(path) as fh:
            text = fh.read()
    finally:
        os.remove(path)
    return text


@functools.cache
def ipopt_options() -> dict[str, str]:
    """Ipopt's own options with their types ('int', 'float', 'str:a|b|...'), from its
    documentation."""
    types = {"sb": "str:yes|no"}  # an undocumented switch (the banner)
    for block in ipopt_documentation().split("\\anchor OPT_")[1:]:
        name = block.split("\n", 1)[0].strip()
        kind = re.search(r"this (integer|real|string) option", block)
        if kind is None:
            types[name] = "any"
            continue
        kind = {"integer": "int", "real": "float", "string": "str"}[kind[1]]
        values = re.findall(r"^ - ([^:\s]+):", block.split("Possible values:", 1)[-1], re.M)
        if kind == "str" and "Possible values:" in block and values and "*" not in values:
            kind = "str:" + "|".join(values)
        types[name] = kind
    return types


#: one side of a documented range: 'lo <' or 'lo &le;' before the name, '< hi' or '&le; hi' after
_RANGE = re.compile(
    r"valid range for this (?:integer|real) option is (?:(\S+) (<|&le;) )?(\w+)(?: (<|&le;) (\S+))?"
)


@functools.cache
def ipopt_ranges() -> dict[str, tuple[float, bool, float, bool]]:
    """(lower, lower inclusive, upper, upper inclusive) of Ipopt's numeric options, where its
    documentation states a finite bound ('0 &le; max_iter', '0 < mu_init')."""
    ranges = {}
    for m in _RANGE.finditer(ipopt_documentation()):
        lo, lo_op, name, hi_op, hi = m.groups()
        lo = -float("inf") if lo is None else float(lo.replace("+inf", "inf"))
        hi = float("inf") if hi is None else float(hi.replace("+inf", "inf"))
        if lo > -float("inf") or hi < float("inf"):
            ranges[name] = (lo, lo_op == "&le;", hi, hi_op == "&le;")
    return ranges


def check_range(name: str, value, owner: str) -> None:
    """A ValueError if the number 'value' of Ipopt's option 'name' is outside its range."""
    if name not in ipopt_ranges() or isinstance(value, (bool, str)):
        return
    lo, lo_in, hi, hi_in = ipopt_ranges()[name]
    below = value < lo or (value == lo and not lo_in)
    above = value > hi or (value == hi and not hi_in)
    if below or above or value != value:
        low = f"{lo:g} {'<=' if lo_in else '<'} " if lo > -float("inf") else ""
        high = f" {'<=' if hi_in else '<'} {hi:g}" if hi < float("inf") else ""
        raise ValueError(f"{owner} option {name!r} must satisfy {low}{name}{high}, got {value}")


@register_solver("ipopt")
class Ipopt(Solver):
    """Ipopt, the interior-point method (the default and the reference)."""

    plugin = "ipopt"
    native = "ipopt"
    wall_time_limit = True

    @classmethod
    def native_option_types(cls) -> dict[str, str]:
        return ipopt_options()

    def check_native_value(self, key: str, value, owner: str) -> None:
        check_range(key, value, owner)

    def quiet_options(self, verbose: bool) -> dict:
        return {"print_time": False, "ipopt": {"print_level": 5 if verbose else 0, "sb": "yes"}}

    def warm_start_options(self) -> dict:
        """Start at the given primal-dual point, pushed only 1e-9 off the bounds."""
        return {
            "warm_start_init_point": "yes",
            "warm_start_bound_push": 1e-9,
            "warm_start_bound_frac": 1e-9,
            "warm_start_slack_bound_push": 1e-9,
            "warm_start_slack_bound_frac": 1e-9,
            "warm_start_mult_bound_push": 1e-9,
            "mu_strategy": "adaptive",
        }

    def limit_options(self, max_iter: int | None, max_time: float | None) -> dict:
        check_limits(max_iter, max_time)
        opts = {} if max_iter is None else {"max_iter": int(max_iter)}
        return opts if max_time is None else {**opts, "max_wall_time": float(max_time)}

    def shared_functions(self) -> dict[str, str]:
        return {"grad_f": "nlp_grad_f", "jac_g": "nlp_jac_g", "hess_lag": "nlp_hess_l"}

    def codegen_key(self, top: dict, native: dict) -> dict:
        key = super().codegen_key(top, native)
        if "hessian_approximation" in native:
            key["hessian_approximation"] = native["hessian_approximation"]
        return key

    def outcome(self, stats: dict) -> tuple[str, str]:
        status = str(stats.get("return_status", "unknown"))
        return _OUTCOMES.get(status, unified_outcome(stats)), status
