"""Reading the benchmark: accuracy against solve time, and closed-loop step times.

'nmpc bench' writes every cell of its matrix to a JSON document (benchmarks/report/results.json
holds the full run of this repository). This script loads it with nmpc.benchmarks.suite.load,
prints the best cell of every problem and scenario (nmpc.benchmarks.report.best_summary) and
draws two read-outs: the cart-pole swing-up's re-simulation error against the median solve
time for each method at N = 10, 20, 50 (collocation reaches 1e-6 where shooting stays at
5e-3), and the 95th percentile of the closed-loop step time per method in every scenario
(multiple shooting is the fastest in each).
"""

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from nmpc.benchmarks import report
from nmpc.benchmarks.suite import load

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "report" / "results.json"
parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="accepted for uniformity (instant)")
parser.add_argument("--out", default="benchmark_readout.png", help="the figure to write")
parser.add_argument("--results", default=RESULTS, help="a results document of 'nmpc bench'")
args = parser.parse_args()

doc = load(args.results)
print("\n".join(report.best_summary(doc)))
colors = report.method_colors(doc)

fig = Figure(figsize=(12, 4.8), layout="constrained")
ax_open, ax_loop = fig.subplots(1, 2, width_ratios=[1, 1.3])
cells = report.groups(doc, "open_loop")["cartpole_swingup"]
for method in dict.fromkeys(c["spec"]["method"] for c in cells):
    mine = [c for c in cells if c["spec"]["method"] == method and report.accuracy(c) is not None]
    t = [1e3 * c["timing"]["solve_time_median"] for c in mine]
    a = [max(report.accuracy(c), 1e-12) for c in mine]
    ax_open.plot(t, a, "o-", color=colors[method], label=method)
    for c, ti, ai in zip(mine, t, a, strict=True):
        ax_open.annotate(f"{c['metrics']['N']}", (ti, ai), fontsize=7, xytext=(3, 3),
                         textcoords="offset points")  # fmt: skip
ax_open.set(xscale="log", yscale="log", xlabel="median solve time [ms]")
ax_open.set_ylabel("re-simulation error (final state, path)")
ax_open.set_title("cart-pole swing-up, open loop (labels: N)", fontsize=10)
ax_open.legend(fontsize=7)

loops = report.groups(doc, "closed_loop")
methods = list(dict.fromkeys(c["spec"]["method"] for cs in loops.values() for c in cs))
width = 0.8 / len(methods)
for j, method in enumerate(methods):
    p95 = [
        next((1e3 * c["timing"]["step_time_p95"] for c in cs if c["spec"]["method"] == method),
             np.nan)
        for cs in loops.values()
    ]  # fmt: skip
    ax_loop.bar(np.arange(len(loops)) + j * width, p95, width, color=colors[method], label=method)
ax_loop.set_xticks(np.arange(len(loops)) + 0.4 - width / 2, list(loops), fontsize=8)
ax_loop.set(yscale="log", ylabel="step time p95 [ms]")
ax_loop.set_title("closed loop: 95th percentile of the time per MPC step", fontsize=10)
ax_loop.legend(fontsize=7, ncols=2)
fig.suptitle(f"nmpc bench, {doc['created'][:10]}: {doc['environment'].get('cpu', '')}")
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
