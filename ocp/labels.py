"""Component names and their units, shared by every plot and summary.

A label such as 'px [m]' carries its unit; the bare names of the models of 'ocp.models'
('px', 'vx', 'phi', 'p', 'v', 'a', 'delta', 'f1', ...) are looked up in 'UNITS'. Panels
group runs of components that share a unit (positions, velocities, angles, rates).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

#: units of the bare state and control names of 'ocp.models' (quadrotor, bicycle)
UNITS: dict[str, str] = {
    **dict.fromkeys(("px", "py", "pz"), "m"),
    **dict.fromkeys(("vx", "vy", "vz", "v"), "m/s"),
    **dict.fromkeys(("phi", "theta", "psi", "delta"), "rad"),
    **dict.fromkeys(("p", "q", "r"), "rad/s"),
    **dict.fromkeys(("f1", "f2", "f3", "f4"), "N"),
    "a": "m/s^2",
}

#: what a panel of several components sharing one unit shows
_QUANTITY = {
    "m": "position",
    "m/s": "velocity",
    "rad": "angle",
    "rad/s": "angular rate",
    "N": "thrust",
    "m/s^2": "acceleration",
}

_LABELLED = re.compile(r"^(.*\S)\s+\[([^\]]+)\]$")  # "px [m]", not "x[0]"


def split_unit(name: str) -> tuple[str, str | None]:
    """('px', 'm') for 'px [m]' or a bare name in 'UNITS'; (name, None) otherwise."""
    m = _LABELLED.match(name)
    if m:
        return m.group(1), m.group(2)
    return name, UNITS.get(name)


def pretty_unit(unit: str) -> str:
    """A unit for display ('m/s^2' -> 'm/s²')."""
    return unit.replace("^2", "²").replace("^3", "³")


def component_groups(names: Sequence[str], grouped: bool, size: int) -> list[list[int]]:
    """Panels of component indices: one each, or runs of a shared unit of at most 'size'."""
    if not grouped:
        return [[i] for i in range(len(names))]
    groups: list[list[int]] = []
    last: object = object()
    for i, name in enumerate(names):
        unit = split_unit(name)[1]
        if groups and unit == last and len(groups[-1]) < size:
            groups[-1].append(i)
        else:
            groups.append([i])
        last = unit
    return groups


def group_label(names: Sequence[str]) -> str:
    """The y label of a panel showing 'names', with the unit when they share one."""
    parts = [split_unit(n) for n in names]
    units = {u for _, u in parts}
    if len(parts) == 1:
        base, unit = parts[0]
        return base if unit is None else f"{base} [{pretty_unit(unit)}]"
    if len(units) == 1 and None not in units:
        unit = units.pop()
        quantity = _QUANTITY.get(unit, ", ".join(b for b, _ in parts))
        return f"{quantity} [{pretty_unit(unit)}]"
    return ", ".join(names)
