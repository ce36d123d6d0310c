"""State estimation (issue 12): the EKF and the MHE against an independent Kalman filter, the
MHE's state bounds, measurements declared in the DSL, and what bad input they reject."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from nmpc.mpc import EKF, ESTIMATORS, MHE, Estimator, get_estimator
from nmpc.ocp.problem import OCP

DT = 0.1
#: process noise std of position, velocity (held over each period), force d, offset b
Q_STD = np.array([0.01, 0.05, 0.02, 0.005])
#: measurement noise std of the biased position sensor and of the unbiased coarse one
R_STD = np.array([0.02, 0.2])
A = np.array([[0.0, 1.0], [-1.0, -0.5]])


def oscillator() -> OCP:
    """A damped oscillator p'' = -p - 0.5 p' + u + d with a constant force d, measured by a
    position sensor with a constant offset b and by a coarse unbiased one."""
    ocp = OCP("oscillator")
    x = ocp.state("x", 2)
    u = ocp.control("u", 1)
    d = ocp.parameter("d", 1, value=0.0)
    b = ocp.parameter("b", 1, value=0.0)
    ocp.dynamics(ca.mtimes(ca.DM(A), x) + ca.vertcat(0, u + d))
    ocp.measurement("position", x[0] + b, std=R_STD[0])
    ocp.measurement("gps", x[0], std=R_STD[1])
    ocp.initial_state()
    ocp.horizon(1.0)
    return ocp


def kalman_filter(steps: int, seed: int = 1):
    """The linear Kalman filter of the augmented oscillator z = [p, v, d, b], written
    independently: exact zero-order-hold discretisation by the matrix exponential (Van Loan's
    block for the held noise), Joseph-form update. Returns the measurements, the commands and
    the filtered (z, P) at every step."""
    Az = np.zeros((4, 4))
    Az[:2, :2], Az[1, 2] = A, 1.0
    Bz = np.array([[0.0], [1.0], [0.0], [0.0]])
    M = np.zeros((9, 9))
    M[:4, :4], M[:4, 4:5], M[:4, 5:] = Az, Bz, np.eye(4)
    E = expm(M * DT)
    Ad, Bd, Gd = E[:4, :4], E[:4, 4:5], E[:4, 5:]
    Qd = Gd @ np.diag(Q_STD**2) @ Gd.T
    C = np.array([[1.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0]])
    R = np.diag(R_STD**2)
    rng = np.random.default_rng(seed)
    truth = np.array([1.0, 0.0, 0.3, 0.05])
    z, P = np.zeros(4), np.diag([0.5, 0.5, 0.5, 0.1]) ** 2
    ys, us, out = [], [], []
    for k in range(steps):
        y = C @ truth + R_STD * rng.standard_normal(2)
        if k:
            z, P = Ad @ z + Bd @ us[-1], Ad @ P @ Ad.T + Qd
        K = np.linalg.solve(C @ P @ C.T + R, C @ P).T
        z = z + K @ (y - C @ z)
        IKC = np.eye(4) - K @ C
        P = IKC @ P @ IKC.T + K @ R @ K.T
        ys.append(y)
        out.append((z, P))
        us.append(np.array([np.sin(0.3 * k)]))
        truth = Ad @ truth + Bd @ us[-1]
    return ys, us, out


def _options(**extra) -> dict:
    return dict(
        disturbance=["d", "b"],
        process_std=Q_STD[:2],
        disturbance_std=Q_STD[2:],
        initial_std=[0.5, 0.5, 0.5, 0.1],
        substeps=8,
        **extra,
    )


@pytest.mark.parametrize(
    "make",
    [
        lambda ocp: EKF(ocp, **_options()),
        lambda ocp: MHE(ocp, **_options(dt=DT, window=8, method="multiple_shooting:substeps=8")),
        lambda ocp: MHE(ocp, **_options(dt=DT, window=6, method="collocation")),
    ],
    ids=["ekf", "mhe-multiple-shooting", "mhe-collocation"],
)
def test_ekf_and_mhe_equal_the_linear_kalman_filter(make):
    steps = 30
    ys, us, kf = kalman_filter(steps)
    est = make(oscillator())
    est.reset(np.zeros(2), 0.0, d0=[0.0, 0.0])
    dz, dP, sources = [], [], set()
    for k in range(steps):
        z, P = est.update(ys[k], us[k - 1] if k else None, k * DT)
        dz.append(np.max(np.abs(z - kf[k][0])))
        dP.append(np.max(np.abs(P - kf[k][1])))
        sources.add(getattr(est, "last", {}).get("source", "ekf"))
    print(f"\n{type(est).__name__}: max |z - z_KF| {max(dz):.1e}, max |P - P_KF| {max(dP):.1e}")
    # measured 3.5e-10 (RK4, 8 substeps against the matrix exponential) and 7e-11; 10x
    assert max(dz) < 4e-9
    assert max(dP) < 4e-9
    if isinstance(est, MHE):
        assert "mhe" in sources  # the window NLP produced the later estimates


def reactor() -> OCP:
    """The gas-phase reactor 2A -> B (k = 0.16) measured by its total pressure cA + cB, with
    concentrations that cannot be negative (Haseltine and Rawlings' EKF counter-example)."""
    ocp = OCP("reactor")
    c = ocp.state("c", 2, lb=0.0)
    ocp.dynamics(ca.vertcat(-2 * 0.16 * c[0] ** 2, 0.16 * c[0] ** 2))
    ocp.measurement("pressure", c[0] + c[1], std=0.1)
    ocp.horizon(1.0)
    return ocp


def test_mhe_bounds_beat_the_ekf_where_a_state_bound_is_active():
    dt, steps = 0.25, 121
    times = dt * np.arange(steps)
    truth = solve_ivp(
        lambda t, c: [-0.32 * c[0] ** 2, 0.16 * c[0] ** 2],
        (0, times[-1]),
        [3.0, 1.0],
        t_eval=times,
        rtol=1e-12,
        atol=1e-12,
    ).y.T
    y = truth.sum(axis=1) + 0.1 * np.random.default_rng(0).standard_normal(steps)
    options = dict(process_std=0.001 / dt, initial_std=6.0)  # 0.001 per period
    rmse, lowest = {}, {}
    for est in (EKF(reactor(), **options), MHE(reactor(), dt=dt, window=10, **options)):
        est.reset([0.1, 4.5], 0.0)  # a poor prior: nearly all B
        Z = np.array([est.update(y[i : i + 1], None, times[i])[0] for i in range(steps)])
        later = times >= 10 * dt  # once the MHE's window is full
        rmse[est.name] = float(np.sqrt(np.mean(np.sum((Z - truth)[later] ** 2, axis=1))))
        lowest[est.name] = float(Z[later, 0].min())
    print(
        f"\nreactor from a poor prior, estimation RMSE over t >= 2.5 s: EKF {rmse['ekf']:.3f}, "
        f"MHE {rmse['mhe']:.3f}; lowest estimated cA: EKF {lowest['ekf']:.2f}, "
        f"MHE {lowest['mhe']:.1e}"
    )
    assert lowest["ekf"] < -1.0  # the EKF settles on a negative concentration
    assert lowest["mhe"] > -1e-6  # the MHE keeps cA >= 0 (Ipopt's bound tolerance)
    assert rmse["mhe"] < 0.5 * rmse["ekf"]  # measured 0.52 against 3.87


def test_estimators_are_selected_like_transcriptions():
    assert set(ESTIMATORS) >= {"ekf", "mhe"}
    ocp = oscillator()
    mhe = get_estimator("mhe:window=5", ocp, dt=DT, disturbance=["d"])
    assert isinstance(mhe, MHE) and mhe.window == 5 and mhe.nz == 3
    assert isinstance(get_estimator(EKF, ocp), EKF)
    ekf = EKF(ocp, measure=["gps"])
    assert get_estimator(ekf) is ekf and ekf.model.ny == 1
    assert np.allclose(ekf.model.output([0.4, 1.0]), [0.4])
    assert isinstance(ekf, Estimator)


def test_bad_estimator_input_is_named():
    ocp = oscillator()
    with pytest.raises(ValueError, match="unknown estimator 'ukf'"):
        get_estimator("ukf", ocp)
    with pytest.raises(TypeError, match="needs an ocp"):
        get_estimator("ekf")
    with pytest.raises(TypeError, match="ocp must be an OCP"):
        EKF("oscillator")
    with pytest.raises(ValueError, match="unknown measurement 'lidar'"):
        EKF(ocp, measure=["lidar"])
    with pytest.raises(ValueError, match="unknown parameter 'm'"):
        EKF(ocp, disturbance=["m"])
    with pytest.raises(ValueError, match="process_std must have 2 entries"):
        EKF(ocp, process_std=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="must be positive"):
        EKF(ocp, measurement_std={"gps": 0.0})
    with pytest.raises(ValueError, match="measurement_std: unknown names"):
        EKF(ocp, measurement_std={"radar": 1.0})
    with pytest.raises(ValueError, match="window must be a positive"):
        MHE(ocp, dt=DT, window=0)
    with pytest.raises(ValueError, match="dt must be a positive"):
        MHE(ocp, dt=-1.0)
    with pytest.raises(ValueError, match="one control per interval"):
        MHE(ocp, dt=DT, method="piecewise_constant:segments=2")
    bare = OCP("bare")
    x = bare.state("x")
    bare.dynamics(-x)
    bare.horizon(1.0)
    with pytest.raises(ValueError, match="declares no measurements"):
        EKF(bare)
    ekf = EKF(ocp)
    ekf.reset([0.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="measurement y must have 2 entries"):
        ekf.update([0.0], None, 1.0)
    ekf.update([0.0, 0.0], None, 1.0)
    with pytest.raises(ValueError, match="before the previous one"):
        ekf.update([0.0, 0.0], [0.0], 0.5)
    with pytest.raises(ValueError, match="needs the command u"):
        ekf.update([0.0, 0.0], None, 1.1)
    mhe = MHE(ocp, dt=DT)
    mhe.update([0.0, 0.0], None, 0.0)
    with pytest.raises(ValueError, match="samples every dt"):
        mhe.update([0.0, 0.0], [0.0], 0.25)


def test_closed_loop_checks_its_estimator_and_failure_check():
    from nmpc.mpc import ModelPlant, closed_loop
    from nmpc.mpc.lqr import LQR

    ocp = oscillator()
    ctrl = LQR(np.zeros((1, 2)), np.zeros(2), np.zeros(1), DT)
    plant = ModelPlant(ocp, params={"d": 0.0, "b": 0.0})
    with pytest.raises(TypeError, match="estimator must be an Estimator"):
        closed_loop(ctrl, plant, steps=1, estimator="ekf")
    with pytest.raises(TypeError, match="failure must be a function"):
        closed_loop(ctrl, plant, steps=1, failure="crash")
    small = LQR(np.zeros((1, 1)), np.zeros(1), np.zeros(1), DT)
    with pytest.raises(ValueError, match="the estimator estimates 2 states"):
        closed_loop(small, plant, steps=1, estimator=EKF(ocp))


def test_measurement_declarations_are_checked():
    ocp = OCP("m")
    x = ocp.state("x", 2)
    u = ocp.control("u")
    ocp.dynamics(ca.vertcat(x[1], u))
    ocp.horizon(1.0)
    ocp.measurement("p", x[0], std=0.1)
    with pytest.raises(ValueError, match="already declared"):
        ocp.measurement("p", x[1])
    with pytest.raises(ValueError, match="std must be positive"):
        ocp.measurement("v", x[1], std=-1.0)
    with pytest.raises(ValueError, match="std must have 2 entries"):
        ocp.measurement("both", x, std=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="identifier"):
        ocp.measurement("x pos", x[0])
    ocp.measurement("force", u)
    with pytest.raises(ValueError, match=r"measurements uses symbols .*\['u'\]"):
        ocp.compile()


#: the shortened figure-eight: the 1.5 s speed ramp, then half a lap at full speed (the window)
FIGURE8 = 3.5
#: the car circle: 3 s of its lap window after t = 4 s
CIRCLE = 7.0


@pytest.mark.parametrize("estimator", ["ekf", "mhe"])
def test_drone_figure8_on_position_and_attitude_through_wind_payload_noise_and_delay(estimator):
    from nmpc.sims.runner import run
    from nmpc.sims.scenarios import Mismatch, build

    mismatch = Mismatch(
        noise={"position": 0.002, "attitude": 0.01},
        delay=1,
        wind=(0.05, 0.0, 0.0),
        payload=0.2 * 0.027,  # 20 % of the drone's mass
    )
    res = run(
        build("drone", "figure8", mismatch),
        duration=FIGURE8,
        estimator=estimator,
        measure=["position", "attitude"],
    )
    k = res.estimator.model.parameters(res.trace.x_hat[-1])["k"][0]
    print(
        f"\nfigure8 with {estimator}, position and attitude measured, wind, payload, noise, "
        f"delay 1: tracking RMSE {res.rmse() * 1e3:.2f} mm, estimation RMSE position "
        f"{res.estimation_rmse() * 1e3:.2f} mm, velocity {res.estimation_rmse([3, 4, 5]):.3f} "
        f"m/s over t >= {res.window} s; thrust gain k = {k:.3f} (1 / 1.2 = 0.833)"
    )
    # no failed step: each solve converged or (under the default deadline) was capped
    assert not res.trace.failure and res.trace.summary()["failed_steps"] == 0
    assert res.rmse() < 0.03  # measured 8.7 mm with either estimator
    assert k == pytest.approx(1 / 1.2, abs=0.01)  # the payload is learned as the thrust gain


def test_car_circle_through_noise_delay_and_slippery_floor():
    from nmpc.sims.runner import run
    from nmpc.sims.scenarios import Mismatch, build

    res = run(build("car", "circle", Mismatch(noise=0.01, delay=2, friction=0.5)), duration=CIRCLE)
    print(
        f"\ncar circle with noise 0.01 on every state, delay 2, friction x0.5: tracking RMSE "
        f"{res.rmse() * 1e3:.2f} mm, estimation RMSE {res.estimation_rmse() * 1e3:.2f} mm over "
        f"t >= {res.window} s"
    )
    assert not res.trace.failure and res.trace.summary()["failed_steps"] == 0
    assert res.rmse() < 0.05  # measured 9.7 mm
