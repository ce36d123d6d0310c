"""Every transcription against independent references (issue 2, items 1-4)."""

import numpy as np
import pytest
from conftest import BACKENDS, backend_id
from scipy.integrate import solve_ivp

from nmpc.ocp.library import get_problem
from nmpc.transcription import get_method, resimulate, solve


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
    # optimum: measured 2.21e-4 at N = 50; cubic controls on 10 segments 8.3e-7; 10x that
    assert abs(sol.objective - J) / J < 1e-3
    if name == "polynomial":
        assert abs(sol.objective - J) / J < 8e-6


@pytest.mark.parametrize("backend", BACKENDS, ids=backend_id)
def test_minimum_time_double_integrator(backend):
    name, opts = backend
    sol = solve(get_problem("min_time_double_integrator"), name, N=50, **opts)
    assert sol.success, sol.status
    assert abs(sol.T - 2.0) < 3.5e-7  # measured 3.5e-8 (held), 2.6e-8 (cubic)
    # bang-bang with a single switch at t = 1 (Pontryagin): -1 then +1
    u = sol.control(np.linspace(0.02, 1.98, 99) * sol.T / 2.0)[:, 0]
    switches = np.flatnonzero(np.diff(np.sign(u)) != 0)
    assert len(switches) == 1
    t_switch = np.linspace(0.02, 1.98, 99)[switches[0]] * sol.T / 2.0
    assert abs(t_switch - 1.0) < 0.03  # measured 0.020: the spacing of the sampled times
    assert np.all(np.abs(u) <= 1 + 1e-6)


@pytest.fixture(scope="module")
def cartpole_solutions():
    ocp = get_problem("cartpole_swingup")
    return {backend_id(b): solve(ocp, b[0], N=50, **b[1]) for b in BACKENDS}


def test_cartpole_all_backends_converge_and_agree(cartpole_solutions):
    costs = {}
    for key, sol in cartpole_solutions.items():
        assert sol.success, (key, sol.status)
        np.testing.assert_allclose(sol.x[-1], [0, np.pi, 0, 0], rtol=0, atol=1e-12)  # 1e-13
        assert np.all(np.abs(sol.u) <= 20 + 1e-6)
        costs[key] = sol.objective
    # benchmarks/PROBLEMS.md P1 reference optima (plain CasADi + Ipopt), rounded to 1e-4:
    # measured 4.9e-5 and 3.9e-5 off
    assert costs["multiple_shooting"] == pytest.approx(53.6638, abs=1e-4)
    assert costs["single_shooting"] == pytest.approx(53.6638, abs=1e-4)
    assert costs["collocation-degree3-schemelegendre-controlsinterval"] == pytest.approx(
        53.6628, abs=1e-4
    )
    # cubic controls are a richer family: measured 0.47 % below the held controls
    values = np.array(list(costs.values()))
    assert values.max() / values.min() - 1 < 0.01, costs


def test_cartpole_resimulation_reaches_the_same_final_state(cartpole_solutions):
    for key, sol in cartpole_solutions.items():
        res = resimulate(sol)
        # RK4 with one step of 0.04 s: measured 5.0e-3 with held controls (as in
        # benchmarks/PROBLEMS.md P1), 2.2e-2 with cubic ones (the optimiser moves faster);
        # collocation of degree 3: Legendre 1.9e-6, Radau 1.0e-4 (order 5 against 6); 2-10x.
        tol = {"legendre": 2e-5, "radau": 3e-4, "polynomial": 3e-2}.get(
            key.split("-")[0] if "scheme" not in key else key.split("scheme")[1], 1e-2
        )
        assert res.final_error < tol, (key, res.final_error)
        assert np.max(np.abs(res.x[-1] - [0, np.pi, 0, 0])) < tol


@pytest.mark.parametrize("name", ["multiple_shooting", "polynomial"])
def test_rk4_error_falls_with_fourth_order(name):
    ocp = get_problem("cartpole_swingup")
    opts = {"order": 3, "segments": 10} if name == "polynomial" else {}
    errors = [resimulate(solve(ocp, name, N=50, substeps=m, **opts)).final_error for m in (1, 2)]
    # fourth order predicts a factor 16: measured 26 (held) and 18 (cubic)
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
        # the same optimum from another start: measured 7e-16; Ipopt's tolerance (1e-8)
        # bounds how far the iterates may land apart on another platform
        assert warm.objective == pytest.approx(cartpole_solutions[key].objective, rel=1e-8)
        assert warm.iterations < cartpole_solutions[key].iterations


# -- time-varying problems from t0 != 0 (issue 16) ----------------------------------------------
TV = {
    "A": np.array([[0.0, 1.0], [-2.0, -0.3]]),
    "B": np.array([[0.0], [1.0]]),
    "Q": np.diag([4.0, 0.5]),
    "R": np.array([[0.2]]),
    "Qf": np.diag([2.0, 1.0]),
    "x0": np.array([1.0, -0.5]),
    "t0": 1.3,
    "T": 2.0,
}


def tv_reference(t):
    """r(t) = [cos 1.5 t, -1.5 sin 1.5 t]: the reference in the running and terminal cost."""
    t = np.asarray(t, float)
    return np.stack([np.cos(1.5 * t), -1.5 * np.sin(1.5 * t)], axis=-1)


def tv_disturbance(t):
    """d(t) = [0, sin 2t]: time in the dynamics."""
    return np.array([0.0, np.sin(2.0 * t)])


def tv_tracking_ocp():
    """x' = A x + B u + d(t), J = (x(T) - r(T))' Qf (.) + int (x - r)' Q (x - r) + u' R u."""
    import casadi as ca

    from nmpc.ocp import OCP

    ocp = OCP("tv_tracking")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1)
    r = ocp.reference("r", tv_reference)
    ocp.dynamics(ca.DM(TV["A"]) @ x + ca.DM(TV["B"]) @ u + ca.vertcat(0, ca.sin(2 * ocp.t)))
    e = x - r
    ocp.running_cost(ca.bilin(ca.DM(TV["Q"]), e, e) + ca.bilin(ca.DM(TV["R"]), u, u))
    ocp.terminal_cost(ca.bilin(ca.DM(TV["Qf"]), e, e))
    ocp.initial_state(TV["x0"])
    ocp.horizon(TV["T"])
    return ocp


def tv_tracking_optimum() -> float:
    """The continuous optimum x0' P x0 + 2 s' x0 + c at t0, by scipy (V = x'Px + 2s'x + c):
    -P' = A'P + PA - P G P + Q, -s' = (A - G P)' s - Q r + P d, -c' = r'Qr - s'G s + 2 s'd,
    G = B R^-1 B', P(T) = Qf, s(T) = -Qf r(T), c(T) = r(T)' Qf r(T)."""
    A, B, Q, R, Qf = (TV[k] for k in ("A", "B", "Q", "R", "Qf"))
    G = B @ np.linalg.solve(R, B.T)
    t0, tf = TV["t0"], TV["t0"] + TV["T"]

    def rhs(t, z):
        P, s = z[:4].reshape(2, 2), z[4:6]
        r, d = tv_reference(t), tv_disturbance(t)
        dP = -(A.T @ P + P @ A - P @ G @ P + Q)
        ds = -((A - G @ P).T @ s - Q @ r + P @ d)
        dc = -(r @ Q @ r - s @ G @ s + 2 * s @ d)
        return np.r_[dP.ravel(), ds, dc]

    rT = tv_reference(tf)
    zT = np.r_[Qf.ravel(), -Qf @ rT, rT @ Qf @ rT]
    z = solve_ivp(rhs, (tf, t0), zT, rtol=1e-12, atol=1e-12).y[:, -1]
    P, s, c = z[:4].reshape(2, 2), z[4:6], z[6]
    x0 = TV["x0"]
    return float(x0 @ P @ x0 + 2 * s @ x0 + c)


TV_BACKENDS = [
    *BACKENDS,
    ("polynomial", {"order": 3, "segments": 10, "basis": "chebyshev"}),
    ("polynomial", {"order": 2, "segments": 5, "shooting": "multiple", "substeps": 2}),
]


@pytest.fixture(scope="module")
def tv_optimum():
    return tv_tracking_optimum()


@pytest.fixture(scope="module")
def tv_held_optimum():
    """The held-control problem integrated almost exactly: Legendre collocation of degree 9
    (a second method; its Radau-7 twin agrees to 4.8e-10)."""
    return solve(
        tv_tracking_ocp(), "collocation", N=50, t0=TV["t0"], degree=9, controls="interval"
    ).objective


@pytest.mark.parametrize("backend", TV_BACKENDS, ids=backend_id)
def test_time_varying_tracking_from_t0_matches_the_riccati_optimum(
    backend, tv_optimum, tv_held_optimum
):
    """The reference sampled at every RK stage and collocation point, time in the dynamics,
    and the start time t0 = 1.3 all enter the discrete cost; scipy's backward Riccati sweep of
    the continuous problem and a fine collocation of the held-control problem are the
    independent references."""
    name, opts = backend
    sol = solve(tv_tracking_ocp(), name, N=50, t0=TV["t0"], **opts)
    assert sol.success, sol.status
    assert sol.t[0] == TV["t0"] and sol.t[-1] == pytest.approx(TV["t0"] + TV["T"], abs=1e-12)
    err = abs(sol.objective - tv_optimum) / tv_optimum
    held = opts.get("order", 0) == 0
    if held:
        # held controls are O(h^2) from the continuous optimum: measured 4.8e-4 at N = 50
        assert err < 2e-3
        # and solve the held-control problem: RK4 (one step) measured 2.4e-7 from it,
        # collocation of degree 3 4.8e-10; 10x the RK4 figure
        assert abs(sol.objective - tv_held_optimum) / tv_held_optimum < 2.5e-6
    else:
        # cubic (10 segments) and quadratic (5 segments) controls: measured 8.2e-7; 10x
        assert err < 8e-6


@pytest.mark.parametrize("order", [0, 1, 2, 5, 8])
def test_control_bases_against_numpy_and_scipy(order):
    """Chebyshev T_i(2 sigma - 1) against numpy's chebval, Bernstein against scipy's BPoly."""
    from numpy.polynomial import chebyshev
    from scipy.interpolate import BPoly

    from nmpc.transcription.parametric import basis_values

    sigma = np.linspace(0.0, 1.0, 23)
    unit = np.eye(order + 1)
    cheb = np.array(basis_values(sigma, order, "chebyshev"))
    ref = np.array([chebyshev.chebval(2 * sigma - 1, unit[i]) for i in range(order + 1)])
    np.testing.assert_allclose(cheb, ref, rtol=0, atol=5e-15)  # measured 5.6e-16
    bern = np.array(basis_values(sigma, order, "bernstein"))
    ref = np.array([BPoly(unit[i][:, None], [0.0, 1.0])(sigma) for i in range(order + 1)])
    np.testing.assert_allclose(bern, ref, rtol=0, atol=5e-15)  # measured 5.6e-17; round-off


# -- the warm-start shift (issue 16) --------------------------------------------------------------
SHIFT_N, SHIFT_DT = 20, 0.1
SHIFT_BACKENDS = [
    ("single_shooting", {"substeps": 10}),
    ("multiple_shooting", {"substeps": 10}),
    ("collocation", {"degree": 3, "scheme": "legendre", "controls": "interval"}),
    ("collocation", {"degree": 3, "scheme": "radau", "controls": "interval"}),
    ("collocation", {"degree": 3, "scheme": "legendre", "controls": "points"}),
    ("piecewise_constant", {"segments": 20, "substeps": 10}),
    ("polynomial", {"order": 3, "segments": 20, "substeps": 2}),
    ("polynomial", {"order": 3, "segments": 10, "substeps": 2}),
    ("polynomial", {"order": 2, "segments": 20, "basis": "chebyshev", "shooting": "multiple"}),
]
#: intervals growing linearly from 1 to 2 (in relative length)
NONUNIFORM = np.r_[0.0, np.cumsum(np.linspace(1.0, 2.0, SHIFT_N))]
NONUNIFORM /= NONUNIFORM[-1]


def shift_ocp():
    """The LQ oscillator with |u| <= 1.5 (active over the first steps from x0 = (3, 0)) and the
    terminal cost x' P x of the sampled problem's DARE, its exact cost-to-go once the bound is
    inactive: by the principle of optimality the tail of one step's optimum is the next
    step's optimum (exactly for held controls on a uniform grid)."""
    import casadi as ca

    from nmpc.mpc.lqr import discrete_lqr, discretize
    from nmpc.ocp import OCP, models

    m = get_problem("linear_quadratic").meta
    _, P = discrete_lqr(*discretize(m["A"], m["B"], m["Q"], m["R"], SHIFT_DT))
    ocp = OCP("lq_shift")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1, lb=-1.5, ub=1.5)
    ocp.dynamics(models.linear(x, u, m["A"], m["B"]))
    ocp.running_cost(ca.bilin(ca.DM(m["Q"]), x, x) + ca.bilin(ca.DM(m["R"]), u, u))
    ocp.terminal_cost(ca.bilin(ca.DM(P), x, x))
    ocp.initial_state()
    ocp.horizon(SHIFT_N * SHIFT_DT)
    return ocp


def _overlap(slots, grid, dtau):
    """Indices of the slots that lie where the two horizons overlap, tau <= 1 - dtau in the
    next step's time: point values (states and their constraints) by their own tau, interval
    quantities (controls, collocation equations, path constraints) by their interval's end."""
    ends = grid[np.searchsorted(grid, [s.tau for s in slots], side="right").clip(max=len(grid) - 1)]
    point = {"x", "x0", "gap", "xb"}
    keep = [
        s.index
        for s, end in zip(slots, ends, strict=True)
        if (s.tau if s.kind in point else end) <= 1 - dtau + 1e-12
    ]
    return np.concatenate(keep) if keep else np.zeros(0, dtype=int)


@pytest.mark.parametrize("grid", ["uniform", "nonuniform"])
@pytest.mark.parametrize("backend", SHIFT_BACKENDS, ids=backend_id)
def test_the_shifted_solution_is_the_next_steps_optimum_where_the_horizons_overlap(backend, grid):
    name, opts = backend
    kw = {**opts, "grid": NONUNIFORM} if grid == "nonuniform" else opts
    tight = {"tol": 1e-12}
    first = solve(shift_ocp(), name, N=SHIFT_N, x0=[3.0, 0.0], options=tight, **kw)
    # the next step starts from the predicted state at the end of the first interval
    nxt = solve(shift_ocp(), name, N=SHIFT_N, x0=first.x[1], t0=first.t[1], options=tight, **kw)
    assert first.success and nxt.success
    nlp, a, b = first.nlp, first.result, nxt.result
    g, dtau = nlp.method.grid, float(nlp.method.grid[1])
    assert np.max(np.abs(first.u)) > 1.5 - 1e-6  # the control bound is active

    def errors(w, lam_x, lam_g):
        """Largest differences to the next optimum on the overlap: states at the nodes,
        controls on a fine grid, bound and constraint multipliers."""
        nodes = g <= 1 - dtau + 1e-12
        xs = np.array(nlp.trajectory(w, nxt.p)[1])[:, nodes]
        xn = np.array(nlp.trajectory(b.w, nxt.p)[1])[:, nodes]
        tau = np.linspace(0.0, 1.0 - dtau, 200)
        us = np.array(nlp.control.map(tau.size)(w, nxt.p, tau[None, :]))
        un = np.array(nlp.control.map(tau.size)(b.w, nxt.p, tau[None, :]))
        iw, ig = _overlap(nlp.w_slots, g, dtau), _overlap(nlp.g_slots, g, dtau)
        return (
            np.max(np.abs(xs - xn)),
            np.max(np.abs(us - un)),
            np.max(np.abs(lam_x[iw] - b.lam_x[iw]), initial=0.0),
            np.max(np.abs(lam_g[ig] - b.lam_g[ig]), initial=0.0),
        )

    shifted = errors(nlp.shift_w @ a.w, nlp.shift_w @ a.lam_x, nlp.shift_g @ a.lam_g)
    unshifted = errors(a.w, a.lam_x, a.lam_g)
    print(
        f"\n{backend_id(backend)} {grid}: x, u, lam_x, lam_g shifted",
        *(f"{e:.1e}" for e in shifted),
    )
    polynomial = (
        opts.get("order", 0) > 0
        or opts.get("segments", SHIFT_N) < SHIFT_N
        or opts.get("controls") == "points"  # collocation's polynomial control: measured as
    )  # polynomial-order3-segments20, 2.4e-4 (states) and 2.4e-3 (controls) on a uniform grid
    if grid == "uniform" and not polynomial:
        # exact: measured at most 1.0e-8 (Radau's lam_g), 5e-13 to 3e-10 for the states; 10x
        assert max(shifted) < 1e-7
        return
    # approximate. Non-uniform grid: the shift interpolates between nodes and the next step's
    # held controls switch at other times (measured states 1.0e-2, controls 0.107, lam_x
    # 9.8e-3, lam_g 1.5e-2). Polynomial controls: the held-control DARE is not their
    # cost-to-go, and segments longer than the shift are refitted (measured 1.3e-2, 0.281,
    # 2.9e-2, 0.103). About 2x the measured figures: any slip of the shift costs O(1).
    tol = (0.03, 0.5, 0.06, 0.2) if polynomial else (0.02, 0.2, 0.02, 0.03)
    assert all(e < t for e, t in zip(shifted, tol, strict=True)), (shifted, tol)
    # and the shift does its job: the states 10x closer than unshifted (measured 0.052 worst)
    assert shifted[0] < 0.1 * unshifted[0]


def test_replace_keeps_every_other_option():
    from nmpc.transcription import Collocation, MultipleShooting

    col = Collocation(N=7, degree=2, scheme="radau").replace(path_at_collocation_points=True)
    assert (col.N, col.degree, col.scheme, col.path_at_collocation_points) == (7, 2, "radau", True)
    ms = MultipleShooting(grid=[0.0, 0.2, 1.0], substeps=3).replace(integrator="midpoint")
    assert (ms.N, list(ms.grid), ms.substeps, ms.integrator) == (2, [0.0, 0.2, 1.0], 3, "midpoint")
    assert MultipleShooting(grid=[0.0, 0.2, 1.0]).replace(N=4).N == 4  # N drops the grid


def test_a_second_backend_under_a_taken_name_is_refused():
    from nmpc.transcription import MultipleShooting
    from nmpc.transcription.base import METHODS, register

    with pytest.raises(ValueError, match="'multiple_shooting' is already registered"):
        register("multiple_shooting")(type("Other", (MultipleShooting,), {}))
    assert register("multiple_shooting")(MultipleShooting) is MultipleShooting  # idempotent
    assert METHODS["multiple_shooting"] is MultipleShooting


@pytest.mark.parametrize("backend", BACKENDS, ids=backend_id)
def test_the_declared_guesses_start_the_nlp_and_a_free_final_time_shifts_to_itself(backend):
    """The unscaled starting point holds the declared control and final-time guesses (the
    NLP sees v / scale); the warm-start shift keeps a free final time T."""
    from nmpc.ocp import OCP

    ocp = OCP("guesses")
    x = ocp.state("x", 2)
    u = ocp.control("u", lb=-1, ub=1, scale=0.5, guess=0.3)
    ocp.dynamics([x[1], u])
    ocp.initial_state([1.0, 0.0])
    ocp.final_state([0.0, 0.0])
    ocp.minimize_time(lb=0.5, ub=5.0, guess=3.0)
    name, opts = backend
    opts = {**opts, "segments": 10} if "segments" in opts else opts
    nlp = get_method(name, N=10, **opts).transcribe(ocp)
    T = nlp.T_index
    assert nlp.w0[T] * nlp.T_scale == 3.0
    # held controls, or Bernstein coefficients (all equal to u give u)
    u_slots = np.concatenate([s.index for s in nlp.w_slots if s.kind in ("u", "coef")])
    assert np.allclose(nlp.w0[u_slots] * 0.5, 0.3, rtol=0, atol=1e-15)
    w = np.arange(1.0, nlp.nw + 1.0)
    assert (nlp.shift_w @ w)[T] == w[T]


@pytest.mark.parametrize("name", ["multiple_shooting", "polynomial"])
def test_the_dense_trajectory_of_rk_substeps_lies_on_the_flow(name):
    """With 3 substeps the dense states sit at t_k + j h / 3 on the re-simulated flow
    (DOP853 at rtol 1e-10) of the solution's own controls."""
    ocp = get_problem("linear_quadratic")
    opts = {"order": 3, "segments": 10} if name == "polynomial" else {}
    sol = solve(ocp, name, N=30, substeps=3, **opts)
    assert len(sol.t_fine) == 3 * 30 + 1
    np.testing.assert_allclose(np.diff(sol.t_fine), 0.1 / 3, rtol=0, atol=1e-12)
    res = resimulate(sol, points_per_interval=3)
    # RK4 with substeps of 1/30 s: measured 6.6e-8 (held) and 6.9e-8 (cubic); 10x
    np.testing.assert_allclose(sol.x_fine, res.x, rtol=0, atol=7e-7)


def test_rk_fractions_by_hand():
    """Where RK4 evaluates the right-hand side, in interval time: with 2 substeps the stages
    sit at 0, 1/4 (twice), 1/2 and 3/4 (twice), 1; midpoint at 0, 1/2, 1."""
    from nmpc.transcription.integrators import RungeKutta

    np.testing.assert_array_equal(RungeKutta("rk4", 2).fractions(), [0, 0.25, 0.5, 0.75, 1])
    np.testing.assert_array_equal(RungeKutta("midpoint", 1).fractions(), [0, 0.5, 1])
    # (fractions are rounded to 12 digits, so they can serve as dictionary keys)
    np.testing.assert_allclose(RungeKutta("euler", 3).fractions(), [0, 1 / 3, 2 / 3, 1], atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS, ids=backend_id)
def test_a_path_constraint_on_the_control_holds_at_the_first_node(backend):
    """x' = u pulled to 2 from a given x0 = 0 with u - 5 x <= 1: at t0 only the rows that
    involve u are imposed (a measured x0 is what it is), and this one is, and active."""
    from nmpc.ocp import OCP

    ocp = OCP("first_node")
    x = ocp.state("x")
    u = ocp.control("u", lb=-10, ub=10)
    ocp.dynamics(u)
    ocp.running_cost((x - 2) ** 2 + 0.01 * u**2)
    ocp.path_constraint(u - 5 * x, ub=1.0)
    ocp.initial_state(0.0)
    ocp.horizon(1.0)
    name, opts = backend
    sol = solve(ocp, name, N=10, **{**opts, **({"segments": 10} if "segments" in opts else {})})
    assert sol.success
    assert sol.control(0.0)[0] == pytest.approx(1.0, abs=2e-6)  # measured 1.9e-9, 1.8e-7 (cubic)
