"""Writing a new transcription backend: the implicit trapezoidal rule in 20 lines.

A backend subclasses Transcription, implements build(ctx) with the shared Context (nodes,
controls, path constraints, gaps, the terminal stage) and registers a name, which makes it
selectable everywhere a method is: solve(ocp, "trapezoidal"), MPC(ocp, "trapezoidal:N=20"),
'nmpc solve ... --method trapezoidal'. The rule

    x_{k+1} = x_k + h/2 (f(x_k, u_k) + f(x_{k+1}, u_k)),   J += h/2 (L_k + L_{k+1}),

with the control held on each interval, is second order: on the cart-pole swing-up its
re-simulation error falls as N^-2 (slope 2.0 from N = 40 to 80), against about N^-4 for
multiple shooting with one RK4 step (slope 4.7).
"""

import argparse

import numpy as np
from matplotlib.figure import Figure

from nmpc import resimulate, solve
from nmpc.ocp.library import get_problem
from nmpc.transcription import Context, Transcription, register


@register("trapezoidal")
class Trapezoidal(Transcription):
    """Implicit trapezoidal collocation with piecewise-constant controls."""

    def build(self, ctx: Context) -> None:
        x = ctx.initial_node()  # stage 0 with x_0 and x(t0) = x0
        for k in range(ctx.N):
            u = ctx.interval_control(k, x)  # stage k: u_k and the path constraints at t_k
            t0, t1, h = ctx.tau(k, 0.0), ctx.tau(k + 1, 0.0), ctx.h(k)
            ctx.node(x, u)
            ctx.fine(t0, x, u)
            x_next = ctx.state(t1, defer=True)  # x_{k+1} opens the next stage
            f0, f1 = ctx.dynamics(x, u, t0), ctx.dynamics(x_next, u, t1)
            ctx.gap(x_next, x + h / 2 * (f0 + f1), t1)
            L0, L1 = ctx.running_cost(x, u, t0), ctx.running_cost(x_next, u, t1)
            ctx.add_cost(h / 2 * (L0 + L1))
            x = x_next
        ctx.terminal_stage(x, u)  # x_N, terminal cost and final conditions


parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="fewer grids (the tests use it)")
parser.add_argument("--out", default="custom_transcription.png", help="the figure to write")
args = parser.parse_args()
grids = [10, 20] if args.quick else [10, 20, 40, 80]

ocp = get_problem("cartpole_swingup")
errors = {"trapezoidal": [], "multiple_shooting": []}
for N in grids:
    for method in errors:
        sol = solve(ocp, method, N=N)
        errors[method].append(resimulate(sol).final_error)
        print(f"{method:18s} N = {N:3d}  J = {sol.objective:.5f}  error {errors[method][-1]:.2e}")

fig = Figure(figsize=(6.5, 4.5), layout="constrained")
ax = fig.add_subplot()
for method, err in errors.items():
    order = -np.polyfit(np.log(grids[-2:]), np.log(err[-2:]), 1)[0]  # over the last doubling
    ax.loglog(grids, err, "o-", label=f"{method} (slope -{order:.1f})")
ax.set(xlabel="N (intervals)", ylabel="final-state error of the re-simulated control")
ax.set_title("cart-pole swing-up: a 20-line backend against multiple shooting", fontsize=10)
ax.grid(alpha=0.3, which="both")
ax.legend()
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
