"""The four problem types of the lecture.

Minimum time, terminal control, minimum effort and tracking differ only in the cost (and
whether the final time is free); each is a few lines of the DSL, solved here by Legendre
collocation and compared with its analytic optimum:

- minimum time, x'' = u, |u| <= 1, from (1, 0) to rest at 0: T* = 2 (bang-bang, one switch);
- terminal control, x' = u, |u| <= 1, J = 2 (x(2) - 3)^2: the target is out of reach, J* = 2;
- minimum effort, rest to rest over 1 m in 1 s, J = int u^2: u* = 6 - 12 t, J* = 12 (held
  controls approach it as N grows: 12.005 at N = 50);
- tracking r(t) = sin t with x' = u, J = int (x - r)^2 + 0.01 u^2: x follows r closely.
"""

import argparse

import casadi as ca
import numpy as np
from matplotlib.figure import Figure

from nmpc import OCP, solve

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="coarser grids (the tests use it)")
parser.add_argument("--out", default="problem_types.png", help="the figure to write")
args = parser.parse_args()
N = 20 if args.quick else 50


def double_integrator(name: str) -> tuple[OCP, ca.SX, ca.SX]:
    ocp = OCP(name)
    x = ocp.state(["x [m]", "v [m/s]"])  # a vector named by its components
    u = ocp.control(["u [m/s^2]"], lb=-1, ub=1)
    ocp.dynamics(ca.vertcat(x[1], u))
    return ocp, x, u


# minimum time: J = T with a free final time
ocp, x, u = double_integrator("minimum time")
ocp.initial_state([1, 0])
ocp.final_state([0, 0])
ocp.minimize_time(lb=0.5, ub=5, guess=3)
min_time = solve(ocp, "collocation", N=N)

# terminal control: J = E(x(T)) only
ocp = OCP("terminal control")
x = ocp.state("x")
u = ocp.control("u", lb=-1, ub=1)
ocp.dynamics(u)
ocp.terminal_cost(2.0 * (x - 3.0) ** 2)
ocp.initial_state(0.0)
ocp.horizon(2.0)
terminal = solve(ocp, "collocation", N=N)

# minimum effort: J = integral of u^2, no bounds needed
ocp = OCP("minimum effort")
x = ocp.state("x", 2)
u = ocp.control("u")
ocp.dynamics(ca.vertcat(x[1], u))
ocp.running_cost(u**2)
ocp.initial_state([0, 0])
ocp.final_state([1, 0])
ocp.horizon(1.0)
effort = solve(ocp, "collocation", N=N)

# tracking: a time-varying reference r(t), sampled by the transcription on its own grid
ocp = OCP("tracking")
x = ocp.state("x")
u = ocp.control("u")
r = ocp.reference("r", lambda t: np.sin(t))
ocp.dynamics(u)
ocp.running_cost((x - r) ** 2 + 0.01 * u**2)
ocp.initial_state(0.5)
ocp.horizon(2 * np.pi)
tracking = solve(ocp, "collocation", N=N)

print(f"minimum time    T = {min_time.T:.4f} s     (analytic 2)")
print(f"terminal        J = {terminal.objective:.6f}  (analytic 2)")
print(f"minimum effort  J = {effort.objective:.6f}  (analytic 12)")
print(f"tracking        J = {tracking.objective:.4g}")

fig = Figure(figsize=(10, 6.5), layout="constrained")
axes = fig.subplots(2, 2).ravel()
t = np.linspace(0, min_time.T, 200)
axes[0].plot(t, min_time.control(t), label="u (collocation)")
axes[0].plot(min_time.t, min_time.x[:, 0], ".-", label="x")
axes[0].axvline(1.0, color="k", lw=0.6, ls=":", label="analytic switch")
axes[0].set_title(f"minimum time: T = {min_time.T:.4f} s (T* = 2)")
axes[1].plot(terminal.t, terminal.x[:, 0], ".-", label="x")
axes[1].axhline(3.0, color="k", lw=0.6, ls=":", label="target 3 (out of reach)")
axes[1].set_title(f"terminal control: J = {terminal.objective:.5f} (J* = 2)")
t = np.linspace(0, 1, 200)
axes[2].plot(t, effort.control(t), label="u (collocation)")
axes[2].plot(t, 6 - 12 * t, "k:", label="u* = 6 - 12 t")
axes[2].set_title(f"minimum effort: J = {effort.objective:.5f} (J* = 12)")
t = np.linspace(0, 2 * np.pi, 200)
axes[3].plot(tracking.t_fine, tracking.x_fine[:, 0], label="x")
axes[3].plot(t, np.sin(t), "k:", label="r = sin t")
axes[3].set_title(f"tracking: J = {tracking.objective:.3g}")
for ax in axes:
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
