"""What the benchmark runs on: the library's OCPs and the closed-loop scenarios.

Open-loop problems are the problem library's (``nmpc.ocp.library``). Closed-loop scenarios are
benchmarks/PROBLEMS.md's P2 and P3 against their RK4 model plants (``MODEL_SCENARIOS``) and
every MuJoCo scenario of ``sims.scenarios`` as ``mujoco:VEHICLE/NAME`` (``mujoco:car/circle``).
"""

from __future__ import annotations

import numpy as np

from nmpc.ocp import OCP
from nmpc.ocp.library import PROBLEMS, get_problem

#: benchmarks/PROBLEMS.md's closed loops: problem, steps, and the tracked position components.
MODEL_SCENARIOS: dict[str, dict] = {
    "quadrotor_hover": {"steps": 100, "position": [0, 1, 2]},
    "car_circle": {"steps": 200, "position": [0, 1]},
}
MUJOCO_PREFIX = "mujoco:"


def problem_names() -> list[str]:
    """All open-loop problems: the problem library's."""
    return sorted(PROBLEMS)


def open_loop_x0(ocp: OCP) -> np.ndarray | None:
    """The initial state to solve a parametric-x0 problem from (its ``meta['x0']``)."""
    return np.asarray(ocp.meta["x0"], float) if ocp.x0_parametric else None


def mujoco_scenarios() -> list[str]:
    """``mujoco:VEHICLE/NAME`` for every scenario of ``sims.scenarios``."""
    from nmpc.sims.scenarios import SCENARIOS

    return [f"{MUJOCO_PREFIX}{v}/{n}" for v in sorted(SCENARIOS) for n in sorted(SCENARIOS[v])]


def scenario_names() -> list[str]:
    """All closed-loop scenarios."""
    return sorted(MODEL_SCENARIOS) + mujoco_scenarios()


def parse_mujoco(name: str) -> tuple[str, str]:
    """'mujoco:car/circle' -> ('car', 'circle')."""
    vehicle, sep, scenario = name.removeprefix(MUJOCO_PREFIX).partition("/")
    if not name.startswith(MUJOCO_PREFIX) or not sep:
        raise ValueError(f"a MuJoCo scenario is named mujoco:VEHICLE/NAME, got {name!r}")
    return vehicle, scenario


def describe_problem(name: str) -> str:
    """One line about an open-loop problem."""
    return get_problem(name).meta.get("description", "")


def describe_scenario(name: str) -> str:
    """One line about a closed-loop scenario."""
    if name in MODEL_SCENARIOS:
        spec = MODEL_SCENARIOS[name]
        return f"{describe_problem(name)}, RK4 model plant, {spec['steps']} steps"
    from nmpc.sims.scenarios import SCENARIOS

    vehicle, scenario = parse_mujoco(name)
    doc = " ".join((SCENARIOS[vehicle][scenario].__doc__ or "").strip().split("\n\n")[0].split())
    if len(doc) > 90:
        doc = doc[:90].rsplit(" ", 1)[0] + " ..."
    return f"MuJoCo {vehicle}: {doc}"
