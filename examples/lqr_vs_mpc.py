"""LQR against MPC on a double integrator with a force limit.

The sampled-data LQR (the discrete algebraic Riccati equation of the zero-order-hold
discretisation, solved by scipy) is the optimal feedback while the limit |u| <= 1 is not
reached; clipped, it is no longer optimal. MPC with the LQR cost-to-go as terminal cost
solves the constrained problem over N intervals, so it equals the LQR law near the origin
(checked below) and plans around the limit far from it: from x0 = (3, 0) the clipped LQR
overshoots by 1.2 m, MPC brakes early (0.17 m) at a lower closed-loop cost (12.4 against 14.7).
"""

import argparse

import casadi as ca
import numpy as np

from nmpc import MPC, OCP, ModelPlant, closed_loop
from nmpc.mpc.lqr import LQR
from nmpc.mpc.plots import plot_trace

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="a shorter run (the tests use it)")
parser.add_argument("--out", default="lqr_vs_mpc.png", help="the figure to write")
args = parser.parse_args()
duration, dt, N = (3.0 if args.quick else 8.0), 0.1, 20

ocp = OCP("double integrator, |u| <= 1")
x = ocp.state(["x [m]", "v [m/s]"])
u = ocp.control(["u [m/s^2]"], lb=-1, ub=1)
ocp.dynamics(ca.vertcat(x[1], u))
ocp.running_cost(x[0] ** 2 + 0.01 * u**2)  # x'Qx + u'Ru, Q = diag(1, 0), R = 0.01
ocp.initial_state()  # x0 is the measured state, given at every step
ocp.horizon(N * dt)

target = (np.zeros(2), np.zeros(1))
lqr = LQR.from_ocp(ocp, target, dt, kind="discrete")
mpc = MPC(ocp, "collocation", N=N, dt=dt, terminal_cost="lqr", target=target)

# near the origin the limit is inactive: MPC's first control is the LQR law
small = np.array([0.05, -0.02])
print(f"near the origin |u_mpc - u_lqr| = {abs(mpc.step(small) - lqr.step(small))[0]:.1e}")

traces = {}
for name, ctrl in (("LQR (clipped)", lqr), ("MPC", mpc)):
    ctrl.reset()
    plant = ModelPlant(ocp)
    plant.reset([3.0, 0.0])
    traces[name] = closed_loop(ctrl, plant, duration=duration)
    tr = traces[name]
    cost = dt * np.sum(tr.x[:-1, 0] ** 2 + 0.01 * tr.u[:, 0] ** 2)
    print(f"{name:14s} closed-loop cost {cost:.3f}, overshoot {-tr.x[:, 0].min():.3f} m")

fig = plot_trace(traces["MPC"], title="MPC (solid) against clipped LQR (dotted), from x0 = (3, 0)")
lq = traces["LQR (clipped)"]
for ax, data in zip(fig.axes, (lq.x[:, 0], lq.x[:, 1]), strict=False):
    ax.plot(lq.t, data, "k:", lw=1.5, label="LQR")
    ax.legend(fontsize=7)
fig.axes[2].step(lq.t[:-1], lq.u[:, 0], "k:", where="post", label="LQR")
fig.axes[2].legend(fontsize=7)
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
