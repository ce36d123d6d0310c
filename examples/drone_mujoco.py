"""A quadrotor in MuJoCo tracks a figure-eight by NMPC.

The scenario 'figure8' of nmpc.sims: a Crazyflie-class quadrotor (four rotor thrusts,
0.027 kg, written as MJCF) tracks a lemniscate at up to 2.2 m/s (1.9 mm position RMSE after the
1.5 s start-up over the full 9.5 s run). The prediction model is
ocp.models.quadrotor with its mass, arm, inertia and yaw coefficient read from the MjModel;
the controller is offset-free NMPC on Legendre collocation, N = 20 intervals of 50 ms. The
summary page shows the 3-D path against the reference with a few predicted horizons, the
position error, the rotor thrusts against their limits and the solve times. This is what
'nmpc sim drone --scenario figure8 --method collocation -N 20 --plot drone.png' runs.
"""

import argparse

from nmpc.sims.plots import summary_figure
from nmpc.sims.runner import run
from nmpc.sims.scenarios import build

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="1 s of flight (the tests use it)")
parser.add_argument("--out", default="drone_mujoco.png", help="the figure to write")
args = parser.parse_args()

scenario = build("drone", "figure8")  # Mismatch(wind=..., payload=...) adds model errors
result = run(scenario, "collocation", N=20, duration=1.0 if args.quick else None)
print(repr(result.trace))
print(f"position RMSE {result.rmse() * 1e3:.2f} mm over t >= {result.window:g} s")
summary_figure(
    result.trace,
    "drone",
    args.out,
    title=f"drone figure8, collocation: {scenario.description}",
    **scenario.scenery,
)
print(f"wrote {args.out}")
