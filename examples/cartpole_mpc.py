"""A cart-pole swung up and balanced by MPC.

The library problem 'cartpole_mpc' (|u| <= 20 N, a soft track limit |p| <= 1 m with an exact
L1 penalty, L = 10 (1 + cos theta) + p^2 + ...) is solved by multiple shooting over N = 40
intervals of 50 ms at every step, warm-started from the previous plan shifted by one
interval. The plant integrates the same model with CVODES at 1e-10, not the controller's
RK4. The pole is upright (cos theta < -0.999) from t = 1.1 s on and the cart returns to the
centre.
"""

import argparse

import numpy as np

from nmpc import MPC, ModelPlant, closed_loop
from nmpc.mpc.plots import plot_trace
from nmpc.ocp.library import get_problem

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="a 1 s run (the tests use it)")
parser.add_argument("--out", default="cartpole_mpc.png", help="the figure to write")
args = parser.parse_args()

ocp = get_problem("cartpole_mpc", u_max=20.0, track=1.0)
ctrl = MPC(ocp, "multiple_shooting", N=40, dt=0.05)
plant = ModelPlant(ocp)  # CVODES at 1e-10
plant.reset(np.zeros(4))  # hanging at rest
trace = closed_loop(ctrl, plant, duration=1.0 if args.quick else 5.0)
print(repr(trace))
upright = np.cos(trace.x[:, 1]) < -0.999
print(f"upright (cos theta < -0.999) from t = {trace.t[np.argmax(upright)]:.2f} s"
      if upright.any() else "not upright yet")  # fmt: skip
plot_trace(trace, args.out, title="cart-pole swing-up by MPC (multiple shooting, N = 40)")
print(f"wrote {args.out}")
