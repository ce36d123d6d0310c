"""Every transcription against independent references (issue 2, items 1-4)."""

import numpy as np
import pytest
from conftest import BACKENDS, backend_id
from scipy.integrate import solve_ivp

from nmpc.ocp.library import get_problem
from nmpc.transcription import resimulate, solve


def riccati_cost(meta) -> float:
    """x0' P(0) x0 with -P' = A'P + PA - P B R^-1 B' P + Q, P(T) = Qf, by scipy."""
    A, B, Q, R, Qf, T, x0 = (meta[k] for k in ("A", "B", "Q", "R", "Qf", "T", "x0"))
    n = A.shape[0]

    def dre(t, p):
        P = p.reshape(n, n)
        return -(A.T @ P + P @ A - P @ B @ np.linalg.solve(R, B.T) @ P + Q).ravel()

    out = solve_ivp(dre, (T, 0.0), Qf.ravel(), rtol=1e-12, atol=1e-12)
    P0 = out.y[:, -1].reshape(n, n)
    return float(x0 @ P0 @ x0)


@pytest.mark.parametrize("backend", BACKENDS, ids=backend_id)
def test_linear_quadratic_matches_riccati(backend):
    name, opts = backend
    ocp = get_problem("linear_quadratic")
    J = riccati_cost(ocp.meta)
    sol = solve(ocp, name, N=50, **opts)
    assert sol.success, sol.status
    # piecewise-constant controls (shooting, collocation) are O(h^2) from the continuous
    # optimum: 2.2e-4 at N = 50; cubic controls on 10 segments reach 8e-7.
    assert abs(sol.objective - J) / J < 1e-3
    if name == "polynomial":
        assert abs(sol.objective - J) / J < 1e-5


@pytest.mark.parametrize("backend", BACKENDS, ids=backend_id)
def test_minimum_time_double_integrator(backend):
    name, opts = backend
    sol = solve(get_problem("min_time_double_integrator"), name, N=50, **opts)
    assert sol.success, sol.status
    assert abs(sol.T - 2.0) < 1e-2
    # bang-bang with a single switch at t = 1 (Pontryagin): -1 then +1
    u = sol.control(np.linspace(0.02, 1.98, 99) * sol.T / 2.0)[:, 0]
    switches = np.flatnonzero(np.diff(np.sign(u)) != 0)
    assert len(switches) == 1
    t_switch = np.linspace(0.02, 1.98, 99)[switches[0]] * sol.T / 2.0
    assert abs(t_switch - 1.0) < 0.06
    assert np.all(np.abs(u) <= 1 + 1e-6)


@pytest.fixture(scope="module")
def cartpole_solutions():
    ocp = get_problem("cartpole_swingup")
    return {backend_id(b): solve(ocp, b[0], N=50, **b[1]) for b in BACKENDS}


def test_cartpole_all_backends_converge_and_agree(cartpole_solutions):
    costs = {}
    for key, sol in cartpole_solutions.items():
        assert sol.success, (key, sol.status)
        np.testing.assert_allclose(sol.x[-1], [0, np.pi, 0, 0], atol=1e-6)
        assert np.all(np.abs(sol.u) <= 20 + 1e-6)
        costs[key] = sol.objective
    # benchmarks/PROBLEMS.md P1 reference optima (plain CasADi + Ipopt)
    assert costs["multiple_shooting"] == pytest.approx(53.6638, abs=1e-3)
    assert costs["single_shooting"] == pytest.approx(53.6638, abs=1e-3)
    assert costs["collocation-degree3-schemelegendre-controlsinterval"] == pytest.approx(
        53.6628, abs=1e-3
    )
    values = np.array(list(costs.values()))
    assert values.max() / values.min() - 1 < 0.03, costs


def test_cartpole_resimulation_reaches_the_same_final_state(cartpole_solutions):
    for key, sol in cartpole_solutions.items():
        res = resimulate(sol)
        # RK4 with one step of 0.04 s is accurate to ~5e-3 (benchmarks/PROBLEMS.md P1) with held
        # controls, ~2e-2 with cubic ones (the optimiser moves faster); collocation of
        # degree 3 to ~2e-6.
        tol = {"collocation": 1e-4, "polynomial": 3e-2}.get(key.split("-")[0], 1e-2)
        assert res.final_error < tol, (key, res.final_error)
        assert np.max(np.abs(res.x[-1] - [0, np.pi, 0, 0])) < tol


@pytest.mark.parametrize("name", ["multiple_shooting", "polynomial"])
def test_rk4_error_falls_with_fourth_order(name):
    ocp = get_problem("cartpole_swingup")
    opts = {"order": 3, "segments": 10} if name == "polynomial" else {}
    errors = [resimulate(solve(ocp, name, N=50, substeps=m, **opts)).final_error for m in (1, 2)]
    assert errors[1] < errors[0] / 10, errors


@pytest.mark.parametrize("name", ["collocation", "single_shooting"])
def test_coarse_grid_violates_path_constraints_between_nodes(name):
    from nmpc.ocp import OCP

    # x'' = u heading for a wall at x = 0.5 and back to rest at 0: the trajectory touches
    # the wall between nodes, which a coarse grid cannot see.
    def make():
        ocp = OCP("wall")
        x = ocp.state("x", 2)
        u = ocp.control("u", 1, lb=-5, ub=5)
        ocp.dynamics([x[1], u])
        ocp.running_cost(u**2)
        ocp.path_constraint(x[0], ub=0.5)
        ocp.initial_state([0, 1.5])
        ocp.final_state([0, 0])
        ocp.horizon(3.0)
        return ocp

    coarse = resimulate(solve(make(), name, N=6))
    fine = resimulate(solve(make(), name, N=100))
    assert coarse.path_violation > 1e-2
    assert fine.path_violation < coarse.path_violation / 100


def test_a_solution_of_another_backend_warm_starts_any_backend(cartpole_solutions):
    ocp = get_problem("cartpole_swingup")
    start = cartpole_solutions["collocation-degree3-schemelegendre-controlsinterval"]
    for name, opts in [
        ("polynomial", {"order": 3, "segments": 10}),
        ("piecewise_constant", {"segments": 50}),
        ("multiple_shooting", {}),
    ]:
        key = backend_id((name, opts))
        warm = solve(ocp, name, N=50, guess=start, **opts)
        assert warm.success
        assert warm.objective == pytest.approx(cartpole_solutions[key].objective, rel=1e-8)
        assert warm.iterations < cartpole_solutions[key].iterations
