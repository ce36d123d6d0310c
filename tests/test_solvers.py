"""The solver layer (issue 10): every solver against Ipopt, the registry, option checks,
layouts Fatrop cannot take, prepared solves and their export as a CasADi Function."""

import casadi as ca
import numpy as np
import pytest

from nmpc.mpc import MPC, ModelPlant, closed_loop
from nmpc.ocp.library import get_problem
from nmpc.transcription import (
    OUTCOMES,
    SOLVERS,
    Fatrop,
    Ipopt,
    LayoutError,
    Solver,
    get_solver,
    prepare,
    register_solver,
    solve,
)
from nmpc.transcription.guess import initial_guess

# P1 (cart-pole swing-up, N = 50) against Ipopt: (method, solver, tolerance on u and x).
# Measured max |u - u_ipopt| and |x - x_ipopt|: fatrop 2.7e-14 / 1.4e-14 (MS and collocation:
# the same interior-point iterates), sqp+qrqp 2.0e-8 (MS) and 6.0e-10 (collocation), sqp+hpipm
# 9.3e-9; objectives agree to 7e-10 relative. Tolerances are 10x those.
P1_CASES = [
    ("multiple_shooting", "fatrop", 3e-13),
    ("collocation", "fatrop", 3e-13),
    ("multiple_shooting", "sqp", 2e-7),
    ("collocation", "sqp", 6e-9),
    ("multiple_shooting", "sqp:qpsol=hpipm", 1e-7),
]


@pytest.fixture(scope="module")
def cartpole():
    ocp = get_problem("cartpole_swingup")
    refs = {m: solve(ocp, SPECS[m], N=50) for m in ("multiple_shooting", "collocation")}
    return ocp, refs


#: P1 as benchmarks/PROBLEMS.md states it: the control held on each interval
SPECS = {"multiple_shooting": "multiple_shooting", "collocation": "collocation:controls=interval"}


@pytest.mark.parametrize("method,solver,tol", P1_CASES, ids=lambda c: str(c))
def test_every_solver_finds_the_ipopt_optimum_of_the_cartpole(cartpole, method, solver, tol):
    ocp, refs = cartpole
    ref, sol = refs[method], solve(ocp, SPECS[method], N=50, solver=solver)
    assert ref.success and sol.success and sol.outcome == "success"
    assert sol.objective == pytest.approx(ref.objective, rel=max(tol, 1e-12))
    np.testing.assert_allclose(sol.u, ref.u, atol=tol)
    np.testing.assert_allclose(sol.x, ref.x, atol=tol)
    # benchmarks/PROBLEMS.md's P1 reference objectives (MS 53.6638, Legendre collocation 53.6628)
    expected = {"multiple_shooting": 53.6638, "collocation": 53.6628}[method]
    assert ref.objective == pytest.approx(expected, abs=1e-4)


def test_every_solver_gives_the_first_controls_of_the_p2_closed_loop():
    """Ten steps of the quadrotor hover closed loop, warm-started: the applied controls agree
    with Ipopt's (measured max difference 4.3e-10 for sqp with qrqp, hpipm and osqp,
    8e-12 for fatrop; tolerance 5e-9)."""
    ocp = get_problem("quadrotor_hover")
    controls = {}
    for solver in ("ipopt", "fatrop", "sqp", "sqp:qpsol=hpipm", "sqp:qpsol=osqp"):
        # max_time=None: Ipopt is the reference here, and the default deadline (which only
        # Ipopt has) would cap its cold first solve on a busy machine
        ctrl = MPC(ocp, "multiple_shooting", N=20, dt=0.05, solver=solver, max_time=None)
        plant = ModelPlant(ocp, integrator="rk4", substeps=10)
        plant.reset(ocp.meta["x0"])
        tr = closed_loop(ctrl, plant, steps=10)
        assert tr.success.all(), (solver, tr.status)
        assert ctrl.last.outcome in ("success", "acceptable")
        controls[solver] = tr.u
    for solver, u in controls.items():
        np.testing.assert_allclose(u, controls["ipopt"], atol=5e-9, err_msg=solver)


def test_a_solver_is_a_name_a_class_an_instance_or_a_spec():
    a = get_solver("fatrop:max_iter=50")
    assert isinstance(a, Fatrop) and a.options == {"max_iter": 50}
    assert get_solver(Fatrop, max_iter=50) == a
    assert get_solver(a) is a
    assert get_solver(a, tol=1e-6).options == {"max_iter": 50, "tol": 1e-6}
    assert isinstance(get_solver(), Ipopt) and set(SOLVERS) >= {"ipopt", "fatrop", "sqp"}
    with pytest.raises(ValueError, match="unknown solver 'snopt'"):
        get_solver("snopt")
    with pytest.raises(TypeError, match="solver must be"):
        get_solver(3)


def test_a_new_solver_plugs_in_by_registering():
    @register_solver("ipopt_lbfgs")
    class LimitedMemoryIpopt(Ipopt):
        """Ipopt with a limited-memory Hessian approximation."""

        def nlpsol_options(self, options, verbose=False, layout=None):
            opts = super().nlpsol_options(options, verbose, layout)
            opts["ipopt"]["hessian_approximation"] = "limited-memory"
            return opts

    try:
        ocp = get_problem("cartpole_swingup")
        sol = solve(ocp, "multiple_shooting", N=30, solver="ipopt_lbfgs")
        ref = solve(ocp, "multiple_shooting", N=30)
        assert sol.success and sol.objective == pytest.approx(ref.objective, rel=1e-5)
        assert sol.iterations > ref.iterations  # quasi-Newton, so it is a different solver
        with pytest.raises(ValueError, match="already registered"):
            register_solver("fatrop")(LimitedMemoryIpopt)
    finally:
        SOLVERS.pop("ipopt_lbfgs")


@pytest.mark.parametrize(
    "solver,options,error,words",
    [
        ("ipopt", {"max_iterr": 5}, ValueError, ["'max_iterr'", "'max_iter'"]),
        ("ipopt", {"ipopt.mu_stratgy": "adaptive"}, ValueError, ["'mu_stratgy'", "'mu_strategy'"]),
        ("ipopt", {"max_iter": "abc"}, TypeError, ["'max_iter'", "int"]),
        ("ipopt", {"mu_strategy": "bogus"}, ValueError, ["'mu_strategy'", "adaptive"]),
        ("ipopt", {"exand": True}, ValueError, ["'exand'", "'expand'"]),
        ("fatrop", {"max_itr": 5}, ValueError, ["'max_itr'", "'max_iter'"]),
        ("fatrop", {"tol": "small"}, TypeError, ["'tol'", "float"]),
        ("fatrop", {"nx": [4]}, ValueError, ["'nx'", "stages"]),
        ("sqp", {"max_iters": 5}, ValueError, ["'max_iters'", "'max_iter'"]),
        ("sqp", {"qpsol": "nosuchqp"}, ValueError, ["'qpsol'", "nosuchqp"]),
        ("sqp", {"qpsol_options": {"print_iterr": False}}, ValueError, ["'print_iterr'"]),
    ],
)
def test_options_are_checked_before_anything_is_built(solver, options, error, words, monkeypatch):
    get_solver(solver)  # the option lists are read once, by a one-variable probe
    built = []
    monkeypatch.setattr(ca, "nlpsol", lambda *a, **k: built.append(a) or None)
    with pytest.raises(error) as err:
        prepare(
            get_problem("cartpole_swingup"),
            "multiple_shooting",
            N=10,
            solver=solver,
            options=options,
        )
    for w in words:
        assert w in str(err.value), str(err.value)
    assert not built  # no solver was built


def test_option_lists_have_types():
    ipopt = Ipopt.option_types()
    assert ipopt["ipopt.max_iter"] == "int" and ipopt["ipopt.tol"] == "float"
    assert ipopt["ipopt.mu_strategy"].startswith("str:") and ipopt["expand"] == "bool"
    fatrop = Fatrop.option_types()
    assert fatrop["fatrop.max_iter"] == "int" and fatrop["fatrop.mu_init"] == "float"
    assert SOLVERS["sqp"].option_types()["max_iter"] == "int"


def test_fatrop_on_a_layout_it_cannot_take_is_a_named_error():
    ocp = get_problem("cartpole_swingup")
    with pytest.raises(LayoutError, match="single_shooting|SingleShooting"):
        solve(ocp, "single_shooting", N=20, solver="fatrop")
    free_time = get_problem("min_time_double_integrator")
    with pytest.raises(LayoutError, match="free final time"):
        solve(free_time, "multiple_shooting", N=20, solver="fatrop")
    with pytest.raises(LayoutError, match="hpipm"):
        solve(ocp, "single_shooting", N=20, solver="sqp:qpsol=hpipm")
    assert issubclass(LayoutError, ValueError)


def test_outcomes_are_the_same_for_every_solver():
    ocp = get_problem("cartpole_swingup")
    for solver, cap in (("ipopt", "max_iter"), ("fatrop", "max_iter"), ("sqp", "max_iter")):
        sol = solve(ocp, "multiple_shooting", N=30, solver=solver, options={cap: 2})
        assert not sol.success and sol.outcome == "max_iter", (solver, sol.status)
        assert sol.iterations == 2 + (solver == "fatrop") and sol.message  # Fatrop: one past
    sol = solve(ocp, "multiple_shooting", N=30, options={"max_wall_time": 1e-6})
    assert sol.outcome == "max_time" and sol.status == "Maximum_WallTime_Exceeded"
    assert set(OUTCOMES) >= {"success", "acceptable", "infeasible", "invalid_number", "error"}
    with pytest.raises(ValueError, match="fatrop solver has no wall-time limit"):
        MPC(get_problem("car_circle"), "multiple_shooting", N=5, solver="fatrop", max_time=0.1)


def test_a_prepared_solver_repeats_the_one_call_solve_and_exports_a_function():
    ocp = get_problem("car_circle")
    prepared = prepare(ocp, "multiple_shooting", N=10, solver="fatrop")
    x0 = np.array([2.1, -0.1, np.pi / 2 + 0.1, 1.2])
    first, again = prepared.solve(x0=x0, t0=0.3), prepared.solve(x0=x0, t0=0.3)
    ref = solve(ocp, "multiple_shooting", N=10, x0=x0, t0=0.3)
    np.testing.assert_allclose(again.u, first.u, atol=1e-14)  # a repeat is the same solve
    np.testing.assert_allclose(first.u, ref.u, atol=1e-8)  # Ipopt: measured 4e-11
    F = prepared.to_function()
    nlp = prepared.nlp
    pr = ocp.compile()
    r = pr.reference_samples(0.3 + float(pr.time) * nlp.reference_taus).T
    out = F(t0=0.3, x0=x0, p=ca.DM.zeros(0), r=r, w0=initial_guess(nlp, x0))
    np.testing.assert_allclose(np.array(out["u"]).T, first.u, atol=1e-12)
    assert float(out["f"]) == pytest.approx(first.objective, rel=1e-12)
    assert F.name_in() == ["t0", "x0", "p", "r", "w0"]
    with pytest.raises(TypeError, match="expected an OCP"):
        prepare(ocp.compile(), "multiple_shooting")
    with pytest.raises(TypeError, match="options must be a dict"):
        prepare(ocp, "multiple_shooting", N=10, options=["max_iter=3"])


def test_solver_classes_follow_the_interface():
    for cls in SOLVERS.values():
        assert issubclass(cls, Solver) and cls.plugin and cls.__doc__


@pytest.mark.parametrize(
    "kwargs,error,word",
    [
        ({"compiled": "yes"}, TypeError, "compiled"),
        ({"max_iter": -1}, ValueError, "max_iter"),
        ({"max_iter": 2.5}, TypeError, "max_iter"),
        ({"max_iter": True}, TypeError, "max_iter"),
        ({"max_time": -1.0}, ValueError, "max_time"),
        ({"max_time": "1"}, TypeError, "max_time"),
        ({"solver": 3}, TypeError, "solver"),
        ({"options": "max_iter=3"}, TypeError, "options"),
    ],
)
def test_bad_solver_arguments_to_the_controller_are_named(kwargs, error, word):
    with pytest.raises(error, match=word):
        MPC(get_problem("car_circle"), "multiple_shooting", N=5, dt=0.05, **kwargs)


def test_bad_compiled_flags_are_named():
    ocp = get_problem("cartpole_swingup")
    with pytest.raises(TypeError, match="compiled must be True or False"):
        prepare(ocp, "multiple_shooting", N=5, compiled=1)
    from nmpc.mpc.ilqr import ILQR

    with pytest.raises(TypeError, match="compiled must be True or False"):
        ILQR(get_problem("car_circle"), compiled=None)
