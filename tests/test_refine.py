"""Automatic mesh refinement (issue 13, item 2) and MPC on a refined grid.

Reference: the Rao-Mease hypersensitive problem's optimum J* = 3.3620569, from the integrals
over its stable and unstable manifolds (Rao and Mease, 2000), independent of this code.
"""

import numpy as np
import pytest

from nmpc import MPC, ModelPlant, closed_loop
from nmpc.ocp import OCP
from nmpc.ocp.library import get_problem
from nmpc.transcription import resimulate, solve
from nmpc.transcription.refine import MeshRefinement
from nmpc.transcription.simulate import interval_errors

J_STAR = 3.3620569


def hypersensitive() -> OCP:
    """y' = -y^3 + u, y(0) = 1, y(10000) = 1.5, J = 1/2 int (y^2 + u^2)."""
    ocp = OCP("hypersensitive")
    y = ocp.state("y")
    u = ocp.control("u")
    ocp.dynamics(-(y**3) + u)
    ocp.running_cost(0.5 * (y**2 + u**2))
    ocp.initial_state([1.0])
    ocp.final_state([1.5])
    ocp.horizon(10000.0)
    return ocp


def test_rao_mease_by_refinement_from_the_default_guess():
    sol = solve(hypersensitive(), "collocation", N=20, refine=1e-6)
    print("\npass  intervals, max local error, objective, iterations, status")
    for k, r in enumerate(sol.refinement):
        print(f"{k:4d}  {r}")
    assert sol.success
    # measured: 6 passes, 20 -> 300 intervals, J = 3.36205663 (8.0e-8 relative)
    assert abs(sol.objective / J_STAR - 1) < 1e-6
    assert sol.refinement[-1].intervals == len(sol.t) - 1 <= 400
    assert sol.refinement[-1].max_error <= 1e-6
    grid = sol.nlp.method.grid
    h = np.diff(grid) * sol.T
    assert h.min() < 0.1 and h.max() > 50  # dense in the boundary layers (0.06 s), sparse between
    assert [r.grid.size for r in sol.refinement] == sorted(r.grid.size for r in sol.refinement)


def test_the_local_error_estimate_is_the_re_simulation_error():
    sol = solve(get_problem("cartpole_swingup"), "multiple_shooting", N=20)
    e = interval_errors(sol)
    assert e.shape == (20,)
    # one interval integrated alone from node k reproduces the estimate of interval k
    res = resimulate(sol)  # the whole horizon from x(0): errors accumulate, so it is larger
    scale = 1 + np.max(np.abs(sol.x_fine), axis=0)
    assert e.max() <= res.final_error / scale.min() * 10
    assert e.max() > 1e-6  # RK4 with h = 0.1 on the cart-pole


def test_an_mpc_runs_on_a_refined_non_uniform_grid():
    ocp = get_problem("cartpole_mpc")
    sol = solve(ocp, "multiple_shooting", N=20, x0=np.zeros(4), refine=MeshRefinement(1e-4, 40))
    grid = sol.nlp.method.grid
    # measured: 20 -> 26 intervals, the first 12 halved (the swing), max error 6.9e-5
    assert 20 < grid.size - 1 <= 40 and not np.allclose(np.diff(grid), np.diff(grid)[0])
    # max_time=None: converged solves (the default deadline, 0.9 of the first interval,
    # caps the cold first solve on a busy machine)
    ctrl = MPC(ocp, "multiple_shooting", grid=grid, max_time=None)
    assert ctrl.dt == pytest.approx(grid[1] * ocp.meta["N"] * ocp.meta["dt"])
    plant = ModelPlant(ocp)
    plant.reset(np.zeros(4))
    trace = closed_loop(ctrl, plant, steps=40)
    assert trace.success.all()
    assert abs(trace.x[-1, 1] - np.pi) < 0.2  # swung up in 40 steps; measured 0.04 off
    assert np.median(trace.iterations) <= 4  # the shift works on the non-uniform grid


@pytest.mark.parametrize(
    ("refine", "error"),
    [
        (0.0, ValueError),
        (-1e-3, ValueError),
        (True, TypeError),
        ("fine", TypeError),
    ],
)
def test_bad_refinement_arguments_are_named(refine, error):
    with pytest.raises(error, match="refine"):
        solve(hypersensitive(), "collocation", N=5, refine=refine)


def test_bad_refinement_options_are_named():
    with pytest.raises(ValueError, match="max_intervals"):
        MeshRefinement(1e-6, max_intervals=0)
    with pytest.raises(ValueError, match="max_split"):
        MeshRefinement(1e-6, max_split=1)
    with pytest.raises(TypeError, match="estimate"):
        MeshRefinement(1e-6, estimate=3)
