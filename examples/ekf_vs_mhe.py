"""EKF against MHE on a reactor whose concentrations cannot be negative.

The gas-phase reaction 2A -> B (rate 0.16 cA^2) is measured only by its total pressure
cA + cB. From a poor prior (nearly all B) the extended Kalman filter settles on a negative
concentration of A that explains the pressure just as well (Haseltine and Rawlings' example):
it has no way to use the bound cA >= 0. The moving-horizon estimator solves a small OCP over
the last 10 measurements with the bound as a constraint, and recovers the true state (until
its window is full, at t = 2.5 s, the MHE's estimate is the EKF's).
"""

import argparse

import casadi as ca
import numpy as np
from matplotlib.figure import Figure
from scipy.integrate import solve_ivp

from nmpc.mpc import EKF, MHE
from nmpc.ocp import OCP

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="a shorter run (the tests use it)")
parser.add_argument("--out", default="ekf_vs_mhe.png", help="the figure to write")
args = parser.parse_args()
dt, steps = 0.25, (61 if args.quick else 121)

# the model both estimators filter with: the state bound is part of the OCP
ocp = OCP("reactor")
c = ocp.state(["cA", "cB"], lb=0.0)
ocp.dynamics(ca.vertcat(-2 * 0.16 * c[0] ** 2, 0.16 * c[0] ** 2))
ocp.measurement("pressure", c[0] + c[1], std=0.1)
ocp.horizon(1.0)

# the truth from (3, 1) by scipy, and noisy pressure readings of it
times = dt * np.arange(steps)
truth = solve_ivp(
    lambda t, x: [-0.32 * x[0] ** 2, 0.16 * x[0] ** 2],
    (0, times[-1]),
    [3.0, 1.0],
    t_eval=times,
    rtol=1e-10,
    atol=1e-10,
).y.T
pressure = truth.sum(axis=1) + 0.1 * np.random.default_rng(0).standard_normal(steps)

options = dict(process_std=0.001 / dt, initial_std=6.0)  # small process noise, a vague prior
estimates = {}
for est in (EKF(ocp, **options), MHE(ocp, dt=dt, window=10, **options)):
    est.reset([0.1, 4.5], 0.0)  # the poor prior: nearly all B
    Z = np.array([est.update(pressure[i : i + 1], None, times[i])[0] for i in range(steps)])
    estimates[est.name.upper()] = Z
    later = times >= 10 * dt  # once the MHE's window is full
    rmse = np.sqrt(np.mean(np.sum((Z - truth)[later] ** 2, axis=1)))
    print(f"{est.name.upper()}: RMSE {rmse:.3f} after t = 2.5 s, lowest cA {Z[later, 0].min():.3f}")

fig = Figure(figsize=(10, 4), layout="constrained")
axes = fig.subplots(1, 2, sharex=True)
for i, (ax, name) in enumerate(zip(axes, ("cA", "cB"), strict=True)):
    ax.plot(times, truth[:, i], "k", lw=2, label="truth")
    ax.plot(times, estimates["EKF"][:, i], "C3--", label="EKF")
    ax.plot(times, estimates["MHE"][:, i], "C0", label="MHE (window 10)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{name} [mol/l]")
    ax.grid(alpha=0.3)
axes[0].axhspan(axes[0].get_ylim()[0], 0.0, color="0.9", label="cA < 0 (infeasible)")
axes[0].legend(fontsize=8)
fig.suptitle("state estimation from the total pressure, from a poor prior")
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
