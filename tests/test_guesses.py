"""Partial final states and every solve-time guess form on free-final-time problems (issue 13,
item 4). References: the minimum times of the double integrator x'' = u, |u| <= 1, from
(1, 0): T* = 2 to rest at the origin, T* = sqrt(2) to the origin at any speed (u = -1)."""

import numpy as np
import pytest

from nmpc.ocp import OCP
from nmpc.ocp.library import get_problem
from nmpc.transcription import get_method, solve
from nmpc.transcription.guess import initial_guess


def to_origin(final=(0.0, 0.0), mask=None, guess=None, guess_in="t", **time) -> OCP:
    ocp = OCP("min_time_di")
    ocp.state("x", 2, guess=guess, guess_in=guess_in)
    u = ocp.control("u", lb=-1, ub=1)
    x = ocp.states[0].symbol
    ocp.dynamics([x[1], u])
    ocp.initial_state([1.0, 0.0])
    ocp.final_state(final, mask=mask)
    ocp.minimize_time(**time)
    return ocp


def states_at_nodes(nlp, w) -> np.ndarray:
    index, taus = nlp.state_slots
    order = np.argsort(taus, kind="stable")
    return (w[index] * nlp.x_scale)[order], taus[order]


@pytest.mark.parametrize(
    "final", [dict(final=[0.0, None]), dict(final=[0.0, 5.0], mask=[True, False])]
)
def test_a_partial_final_state_fixes_only_its_components(final):
    ocp = to_origin(**final)
    pr = ocp.compile()
    np.testing.assert_array_equal(np.isnan(pr.x_final), [False, True])
    nlp = get_method("multiple_shooting", N=20).transcribe(ocp)
    X, taus = states_at_nodes(nlp, initial_guess(nlp))
    # the default guess interpolates the fixed position and holds the free speed at x0
    np.testing.assert_allclose(X[:, 0], 1.0 - taus, atol=1e-12)
    np.testing.assert_allclose(X[:, 1], 0.0, atol=1e-12)
    sol = solve(ocp, "collocation", N=20)
    assert sol.success
    assert sol.T == pytest.approx(np.sqrt(2.0), abs=1e-6)  # measured 1e-10
    assert sol.x[-1, 0] == pytest.approx(0.0, abs=1e-8)
    assert sol.x[-1, 1] == pytest.approx(-np.sqrt(2.0), abs=1e-5)


def test_final_constraints_on_single_components_also_pin_the_guess():
    ocp = OCP("pinned")
    x = ocp.state("x", 3)
    ocp.control("u")
    ocp.dynamics([x[1], x[2], ocp.controls[0].symbol])
    ocp.initial_state([0.0, 0.0, 0.0])
    ocp.final_constraint(x[1] == 4)
    ocp.final_constraint(2 * x[2] + 1 == 0)
    ocp.horizon(1.0)
    np.testing.assert_allclose(ocp.compile().x_final, [np.nan, 4.0, -0.5])


def test_bad_final_states_are_named():
    ocp = to_origin()
    with pytest.raises(ValueError, match="final state must have 2 entries"):
        ocp.final_state([0.0, None, 1.0])
    with pytest.raises(ValueError, match="no component is fixed"):
        ocp.final_state([None, None])
    with pytest.raises(ValueError, match="mask must be 2 booleans"):
        ocp.final_state([0.0, 0.0], mask=[1, 0])
    with pytest.raises(ValueError, match="whose value is None"):
        ocp.final_state([0.0, None], mask=[True, True])


@pytest.fixture(scope="module")
def reference():
    return solve(to_origin(), "collocation", N=30)


def guess_forms(reference):
    N = 30
    grid = np.linspace(0.0, 1.0, N + 1)
    line = np.column_stack([1.0 - grid, -np.sin(np.pi * grid)])
    bang = np.where(grid[:-1] < 0.5, -1.0, 1.0)[:, None]
    return {
        "solution": (reference, "t"),
        "callable of tau": (lambda tau: [1.0 - tau, -np.sin(np.pi * tau)], "tau"),
        "callable of t with T": (
            {"x": lambda t: [1.0 - t / 2.5, -np.sin(np.pi * t / 2.5)], "T": 2.5},
            "t",
        ),
        "array on the grid": (line, "t"),
        "dict of arrays": ({"x": line, "u": bang, "T": 2.2}, "t"),
        "final time alone": ({"T": 2.0}, "t"),
    }


@pytest.mark.parametrize(
    "form",
    [
        "solution",
        "callable of tau",
        "callable of t with T",
        "array on the grid",
        "dict of arrays",
        "final time alone",
    ],
)
def test_every_solve_time_guess_form(reference, form):
    guess, guess_in = guess_forms(reference)[form]
    ocp = to_origin()
    nlp = get_method("multiple_shooting", N=30).transcribe(ocp)
    w0 = initial_guess(nlp, guess=guess, guess_in=guess_in)
    X, taus = states_at_nodes(nlp, w0)
    T0 = w0[nlp.T_index] * nlp.T_scale
    expected_T = {"solution": reference.T, "callable of t with T": 2.5, "dict of arrays": 2.2}
    assert T0 == pytest.approx(expected_T.get(form, 2.0 if form == "final time alone" else 1.0))
    if form == "solution":
        np.testing.assert_allclose(X, reference.state(reference.t[0] + taus * reference.T))
    elif form != "final time alone":
        np.testing.assert_allclose(X[:, 0], 1.0 - taus, atol=1e-12)
        np.testing.assert_allclose(X[:, 1], -np.sin(np.pi * taus), atol=1e-12)
    if form == "dict of arrays":
        u = [w0[s.index[0]] for s in sorted(nlp.w_slots, key=lambda s: s.tau) if s.kind == "u"]
        np.testing.assert_allclose(u, np.where(np.arange(30) < 15, -1.0, 1.0))
    sol = solve(ocp, "multiple_shooting", N=30, guess=guess, guess_in=guess_in)
    assert sol.success, (form, sol.status)
    assert sol.T == pytest.approx(2.0, abs=1e-2)  # N = 30 bang-bang: measured |T - 2| < 2e-9


def test_a_declared_guess_in_tau_needs_no_final_time():
    def line(tau):
        return [1.0 - tau, -np.sin(np.pi * tau)]

    for T_guess in (0.5, 3.0):
        ocp = OCP("tau")
        x = ocp.state("x", 2, guess=line, guess_in="tau")
        u = ocp.control("u", lb=-1, ub=1)
        ocp.dynamics([x[1], u])
        ocp.initial_state([1.0, 0.0])
        ocp.final_state([0.0, 0.0])
        ocp.free_time(0.1, 10.0, guess=T_guess)
        ocp.terminal_cost(ocp.T)
        nlp = get_method("collocation", N=10).transcribe(ocp)
        X, taus = states_at_nodes(nlp, initial_guess(nlp))
        np.testing.assert_allclose(X[:, 0], 1.0 - taus, atol=1e-12)
        assert solve(ocp, "collocation", N=10).T == pytest.approx(2.0, abs=1e-6)


def test_one_free_time_guess_rule_and_an_unbounded_final_time():
    ocp = OCP("rule")
    ocp.state("x")
    ocp.free_time(1e-3, 1e3)
    assert ocp.time.guess == pytest.approx(1.0)  # sqrt(lb ub)
    ocp.minimize_time()
    assert ocp.time.guess == 1.0 and np.isinf(ocp.time.ub)  # max(1, 2 lb), unbounded
    ocp.free_time(4.0, np.inf)
    assert ocp.time.guess == 8.0
    sol = solve(to_origin(), "multiple_shooting", N=40)  # minimize_time(): T in [1e-3, inf)
    assert sol.success and sol.T == pytest.approx(2.0, abs=1e-6)


def test_bad_guesses_are_named_before_any_solve():
    ocp = to_origin()
    nlp = get_method("multiple_shooting", N=10).transcribe(ocp)
    cases = [
        ({"speed": 1.0}, ValueError, "not declared"),
        ({"x": np.zeros((7, 2))}, ValueError, r"shape \(11, 2\)"),
        ({"u": np.zeros((10, 3))}, ValueError, r"\(11, 1\) or \(10, 1\)"),
        ({"T": 0.0}, ValueError, "outside its bounds"),
        (np.full((11, 2), np.nan), ValueError, "NaN"),
        (lambda tau: [1.0], ValueError, "expected 2 values"),
    ]
    for guess, error, match in cases:
        with pytest.raises(error, match=match):
            initial_guess(nlp, guess=guess)
    with pytest.raises(ValueError, match="guess_in"):
        initial_guess(nlp, guess=lambda t: [0, 0], guess_in="s")
    fixed = get_method("multiple_shooting", N=10).transcribe(get_problem("cartpole_swingup"))
    with pytest.raises(ValueError, match="horizon is fixed"):
        initial_guess(fixed, guess={"T": 3.0})
    with pytest.raises(TypeError, match="control guess at declaration"):
        OCP("c").control("u", guess=lambda t: 0.0)
    with pytest.raises(ValueError, match="guess_in"):
        OCP("c").state("x", guess_in="time")
    with pytest.raises(ValueError, match="reserved"):
        OCP("c").state("T")
