"""An RC car in MuJoCo follows a circle by NMPC.

The scenario 'circle' of nmpc.sims: a 1:10 Ackermann car (steering servos, a rear motor
through a differential, tyre friction) drives a circle of radius 2 m at 1.5 m/s from an
offset start at rest. The controller predicts with the kinematic bicycle of ocp.models, which
is off by about 10 cm per second of driving (servo lag, slip, drive losses); the online
disturbance estimate of offset-free MPC absorbs that (3.2 mm position RMSE over a lap).
This is what 'nmpc sim car --scenario circle --plot car.png' runs.
"""

import argparse

from nmpc.sims.plots import summary_figure
from nmpc.sims.runner import run
from nmpc.sims.scenarios import build

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="2 s of driving (the tests use it)")
parser.add_argument("--out", default="car_mujoco.png", help="the figure to write")
args = parser.parse_args()

scenario = build("car", "circle")
result = run(scenario, "multiple_shooting", duration=2.0 if args.quick else None)
print(repr(result.trace))
print(f"position RMSE {result.rmse() * 1e3:.2f} mm over t >= {result.window:g} s")
summary_figure(
    result.trace,
    "car",
    args.out,
    title=f"car circle, multiple shooting: {scenario.description}",
    **scenario.scenery,
)
print(f"wrote {args.out}")
