"""Pontryagin's minimum principle checks a direct solution, and solves the problem itself.

The minimum-time double integrator (x'' = u, |u| <= 1, from (1, 0) to rest at the origin)
is solved by Legendre collocation. Its co-state is estimated from the NLP multipliers of the
continuity constraints, lam(t_k) = -lam_g / x_scale, and the check evaluates the Hamiltonian
H = lam' f at the interval midpoints: the control minimises H over the box, and H stays
constant at -1 (free final time, J = T). The indirect method then solves the boundary value
problem of the minimum principle from that guess, with the bang-bang switch as an unknown:
T = 2 s, one switch at t = 1 s, the exact answer.
"""

import argparse

from matplotlib.figure import Figure

from nmpc import solve
from nmpc.ocp.library import get_problem
from nmpc.ocp.pontryagin import check_pontryagin, solve_indirect

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="a coarser grid (the tests use it)")
parser.add_argument("--out", default="pontryagin_check.png", help="the figure to write")
args = parser.parse_args()

ocp = get_problem("min_time_double_integrator")
direct = solve(ocp, "collocation", N=20 if args.quick else 50)
check = check_pontryagin(direct, tol=1e-3)
print(check.summary())
indirect = solve_indirect(ocp, guess=direct)
print(
    f"indirect: T = {indirect.T:.8f} s, switches at {indirect.switch_times} s ({indirect.status})"
)

fig = Figure(figsize=(10, 6.5), layout="constrained")
ax_x, ax_l, ax_u, ax_h = fig.subplots(2, 2, sharex=True).ravel()
names = ["x [m]", "v [m/s]"]
for i in range(2):
    ax_x.plot(indirect.t, indirect.x[:, i], lw=2, label=f"{names[i]}, indirect")
    ax_x.plot(direct.t, direct.x[:, i], "k.", ms=4)
    ax_l.plot(indirect.t, indirect.lam[:, i], lw=2, label=f"lambda_{i + 1}, indirect")
    ax_l.plot(check.t, check.lam[:, i], "k.", ms=4)
ax_x.set_title("states: indirect (lines), collocation (dots)", fontsize=10)
ax_l.set_title("co-states: indirect (lines), NLP multipliers (dots)", fontsize=10)
ax_u.plot(indirect.t, indirect.u[:, 0], lw=2, label="u* = -sign(sigma)")
ax_u.plot(indirect.t, indirect.sigma[:, 0], "--", label="sigma = dH/du = lambda_2")
for s in indirect.switch_times:
    ax_u.axvline(s, color="k", lw=0.7, ls=":", label=f"switch at {s:.6f} s")
ax_u.set_title("bang-bang control and switching function", fontsize=10)
ax_h.plot(check.t_mid, check.H, "k.-", ms=4, label="H at the midpoints (direct)")
ax_h.axhline(check.H_ref, color="C3", lw=1, label=f"H_ref = {check.H_ref:.3f}")
ax_h.set_ylim(check.H_ref - 0.05, check.H_ref + 0.05)
ax_h.set_title(f"Hamiltonian: max |H - H_ref| = {check.H_deviation:.1e}", fontsize=10)
for ax in (ax_x, ax_l, ax_u, ax_h):
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
ax_u.set_xlabel("t [s]")
ax_h.set_xlabel("t [s]")
fig.suptitle(f"minimum time: direct T = {direct.T:.6f} s, indirect T = {indirect.T:.8f} s")
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
