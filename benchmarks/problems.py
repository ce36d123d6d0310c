"""What the benchmark runs on: the library's OCPs, benchmark-only OCPs and closed-loop scenarios.

Open-loop problems are ``ocp.library`` problems plus ``LOCAL_PROBLEMS`` (defined here, because
they exist to test the benchmark: ``bryson_denham`` has a state constraint active on an arc,
which a coarse grid violates between its nodes). Closed-loop scenarios are PROBLEMS.md's
P2 and P3 against their RK4 model plants (``MODEL_SCENARIOS``) and every MuJoCo scenario of
``sims.scenarios`` as ``mujoco:VEHICLE/NAME`` (for example ``mujoco:car/circle``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ocp import OCP, models
from ocp.library import PROBLEMS, get_problem


def bryson_denham(limit: float = 1 / 9) -> OCP:
    """Bryson-Denham: min 1/2 int u^2, x'' = u, (x, v): (0, 1) -> (0, -1) in T = 1, x <= l.

    For l <= 1/6 the constraint is active on [3l, 1 - 3l] and J* = 4 / (9 l) (4 for l = 1/9).
    """
    ocp = OCP("bryson_denham")
    x = ocp.state("x", 2, labels=["x [m]", "v [m/s]"])
    u = ocp.control("u", 1, labels=["u [m/s^2]"])
    ocp.dynamics(models.double_integrator(x, u))
    ocp.running_cost(0.5 * u**2)
    ocp.path_constraint(x[0], ub=limit, name="x <= l")
    ocp.initial_state([0.0, 1.0])
    ocp.final_state([0.0, -1.0])
    ocp.horizon(1.0)
    ocp.meta.update(description="Bryson-Denham: double integrator under a state constraint",
                    N=20, J_opt=4 / (9 * limit))
    return ocp


LOCAL_PROBLEMS: dict[str, Callable[[], OCP]] = {"bryson_denham": bryson_denham}

#: PROBLEMS.md's closed loops: problem, steps, and the tracked position components.
MODEL_SCENARIOS: dict[str, dict] = {
    "quadrotor_hover": {"steps": 100, "position": [0, 1, 2]},
    "car_circle": {"steps": 200, "position": [0, 1]},
}
MUJOCO_PREFIX = "mujoco:"


def problem_names() -> list[str]:
    """All open-loop problems."""
    return sorted(set(PROBLEMS) | set(LOCAL_PROBLEMS))


def make_problem(name: str) -> OCP:
    """A fresh open-loop OCP by name."""
    if name in LOCAL_PROBLEMS:
        return LOCAL_PROBLEMS[name]()
    if name not in PROBLEMS:
        raise ValueError(f"unknown problem {name!r}; choose from {problem_names()}")
    return get_problem(name)


def open_loop_x0(ocp: OCP) -> np.ndarray | None:
    """The initial state to solve a parametric-x0 problem from (its ``meta['x0']``)."""
    return np.asarray(ocp.meta["x0"], float) if ocp.x0_parametric else None


def mujoco_scenarios() -> list[str]:
    """``mujoco:VEHICLE/NAME`` for every scenario of ``sims.scenarios``."""
    from sims.scenarios import SCENARIOS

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
    return make_problem(name).meta.get("description", "")


def describe_scenario(name: str) -> str:
    """One line about a closed-loop scenario."""
    if name in MODEL_SCENARIOS:
        spec = MODEL_SCENARIOS[name]
        return f"{describe_problem(name)}, RK4 model plant, {spec['steps']} steps"
    from sims.scenarios import SCENARIOS

    vehicle, scenario = parse_mujoco(name)
    doc = " ".join((SCENARIOS[vehicle][scenario].__doc__ or "").strip().split("\n\n")[0].split())
    if len(doc) > 90:
        doc = doc[:90].rsplit(" ", 1)[0] + " ..."
    return f"MuJoCo {vehicle}: {doc}"
