"""The HJB value function of the minimum-time double integrator.

The semi-Lagrangian solver iterates V(x) = min_u [dt + V(x + dt f(x, u))] on a grid over
[-2, 2]^2 with |u| <= 1, until the time to reach the target |x|_inf <= 0.05 settles. The
analytic minimum time of x'' = u to the origin is T*(x, v) = v + 2 sqrt(x + v^2 / 2) right of
the switching curve x = -v |v| / 2 and -v + 2 sqrt(-x + v^2 / 2) left of it; the grid
solution follows it up to the target's size and the grid spacing. The greedy feedback of V
is bang-bang, switching on that curve.
"""

import argparse

import numpy as np
from matplotlib.figure import Figure

from nmpc.ocp.hjb import solve_ocp
from nmpc.ocp.library import get_problem

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="a coarser grid (the tests use it)")
parser.add_argument("--out", default="hjb_value.png", help="the figure to write")
args = parser.parse_args()
nodes = 81 if args.quick else 161  # grid spacing 0.05 or 0.025

ocp = get_problem("min_time_double_integrator")  # x'' = u, |u| <= 1, minimum time to rest
hjb = solve_ocp(ocp, nodes=nodes, box=[(-2, 2), (-2, 2)], controls=3, dt=0.05)
print(f"{hjb.iterations} Bellman updates, converged: {hjb.converged}")


def analytic(x, v):
    """T*(x, v) of x'' = u, |u| <= 1, to the origin."""
    right = x + v * np.abs(v) / 2 > 0
    return np.where(right, v + 2 * np.sqrt(np.maximum(x + v**2 / 2, 0)),
                    -v + 2 * np.sqrt(np.maximum(-x + v**2 / 2, 0)))  # fmt: skip


gx, gv = hjb.grid
X, V = np.meshgrid(gx, gv, indexing="ij")
exact = analytic(X, V)
inside = np.isfinite(hjb.values) & (exact < 3.0)
error = np.abs(hjb.values - exact)[inside]
print(f"|V - T*| median {np.median(error):.3f} s, max {error.max():.3f} s where T* < 3 s")
x0 = np.array([1.0, 0.0])
print(f"V(1, 0) = {float(hjb.value(x0)):.3f} s (analytic T* = 2)")

fig = Figure(figsize=(11, 4.6), layout="constrained")
ax, ax_u = fig.subplots(1, 2)
levels = np.arange(0.0, 4.6, 0.5)
cs = ax.contourf(X, V, np.where(np.isfinite(hjb.values), hjb.values, np.nan), levels, extend="max")
ax.contour(X, V, exact, levels=levels, colors="w", linewidths=0.8, linestyles=":")
fig.colorbar(cs, ax=ax, label="V(x) = time to the target [s]")
ax.set_title("V on the grid (colour) and the analytic T* (dotted)", fontsize=10)
U = hjb.policy(np.stack([X.ravel(), V.ravel()], axis=1))[:, 0].reshape(X.shape)
ax_u.pcolormesh(X, V, U, cmap="coolwarm", shading="auto")
s = np.linspace(-2, 2, 200)
for a in (ax, ax_u):
    a.plot(-s * np.abs(s) / 2, s, "k--", lw=1, label="switching curve x = -v|v|/2")
    a.set_xlim(-2, 2)
    a.set_ylim(-2, 2)
    a.set_xlabel("x [m]")
    a.set_ylabel("v [m/s]")
ax_u.set_title("greedy feedback u(x): -1 (blue) or +1 (red)", fontsize=10)
ax_u.legend(fontsize=8, loc="upper right")
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
