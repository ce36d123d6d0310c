"""iLQR swings the cart-pole up, and multiple shooting agrees.

The iterative LQR (Gauss-Newton backward pass, line search, clamped controls) minimises the
same discrete problem as multiple shooting with one RK4 step per interval: the cost
sum_k [int L dt] + E(x_N) with L = 0.01 u^2 + 0.1 p^2 and E = 100 (1 + cos theta) + 10 p^2 +
p'^2 + theta'^2, |u| <= 20 N, from hanging at rest in T = 2 s. Both reach the same swing-up
(or its mirror image) and cost, 0.5639: Ipopt on the NLP is the independent check of iLQR's
solution, and iLQR started at Ipopt's controls stops after one iteration.
"""

import argparse

import casadi as ca
import numpy as np
from matplotlib.figure import Figure

from nmpc import OCP, solve
from nmpc.mpc.ilqr import ILQR
from nmpc.ocp import models

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="a coarser grid (the tests use it)")
parser.add_argument("--out", default="ilqr_swingup.png", help="the figure to write")
args = parser.parse_args()
N, T = (20 if args.quick else 40), 2.0
dt = T / N

ocp = OCP("cart-pole swing-up by iLQR")
x = ocp.state(models.CARTPOLE_LABELS.states)
u = ocp.control(models.CARTPOLE_LABELS.controls, lb=-20, ub=20, guess=1.0)  # a push
ocp.dynamics(models.cartpole(x, u))
ocp.running_cost(0.01 * u**2 + 0.1 * x[0] ** 2)
ocp.terminal_cost(100 * (1 + ca.cos(x[1])) + 10 * x[0] ** 2 + x[2] ** 2 + x[3] ** 2)
ocp.initial_state([0, 0, 0, 0])
ocp.horizon(T)

ilqr = ILQR(ocp, N=N, dt=dt, integrator="rk4", max_iter=200).plan(np.zeros(4))
ms = solve(ocp, "multiple_shooting", N=N)
print(f"iLQR               J = {ilqr.cost:.6f} after {ilqr.iterations} iterations")
print(f"multiple shooting  J = {ms.objective:.6f} after {ms.iterations} Ipopt iterations")
print(f"|J_ilqr - J_ms| = {abs(ilqr.cost - ms.objective):.1e} (the swing may be mirrored)")
# started at Ipopt's solution, iLQR stops at once: the two stationarity conditions agree
again = ILQR(ocp, N=N, dt=dt).plan(np.zeros(4), U0=ms.u)
print(f"iLQR from Ipopt's controls: J = {again.cost:.6f} after {again.iterations} iteration(s)")

t = np.linspace(0, T, N + 1)
fig = Figure(figsize=(10, 6), layout="constrained")
axes = fig.subplots(2, 2, sharex=True).ravel()
for i, ax in enumerate(axes[:3]):
    ax.plot(t, ilqr.x[:, i], lw=2, label="iLQR")
    ax.plot(ms.t, ms.x[:, i], "k:", lw=1.5, label="multiple shooting")
    ax.set_ylabel(models.CARTPOLE_LABELS.states[i])
axes[3].step(t[:-1], ilqr.u[:, 0], where="post", lw=2, label="iLQR")
axes[3].step(ms.t[:-1], ms.u[:, 0], "k:", where="post", lw=1.5, label="multiple shooting")
axes[3].set_ylabel("F [N]")
for ax in axes:
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
axes[2].set_xlabel("t [s]")
axes[3].set_xlabel("t [s]")
fig.suptitle(
    f"cart-pole swing-up: iLQR J = {ilqr.cost:.4f}, multiple shooting J = {ms.objective:.4f}"
)
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
