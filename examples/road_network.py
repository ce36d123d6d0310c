"""The lecture's road network by dynamic programming.

Backward induction V(x) = min_a L(x, a) + V(f(x, a)), V(h) = 0, on the road network of the
lecture (intersections a..h, headings N/S/E/W, travel costs on the edges) gives the
cost-to-go of every intersection and the optimal heading there; following the policy from
'a' gives the shortest route. The table of the lecture: V = a 18, b 17, c 8, d 10, e 7,
f 5, g 2, h 0.
"""

import argparse

from matplotlib.figure import Figure

from nmpc.ocp.dp import backward_induction, follow_policy, road_network

parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
parser.add_argument("--quick", action="store_true", help="accepted for uniformity (instant)")
parser.add_argument("--out", default="road_network.png", help="the figure to write")
args = parser.parse_args()

transitions, goal = road_network()  # transitions[x][heading] = (next intersection, cost)
result = backward_induction(transitions, goal)
route = follow_policy(transitions, result.policy, "a")
print("V:", {x: result.value[x] for x in sorted(result.value)})
print("route from a:", " -> ".join(route), f"(cost {result.value['a']:g})")

# positions of the intersections on a map: east is +x, north is +y
where = {
    "a": (0, 1), "b": (0, 0), "c": (1, 0), "d": (1, 1),
    "e": (2, 1), "f": (2, 0), "g": (3, 0), "h": (3, 1),
}  # fmt: skip
on_route = set(zip(route, route[1:], strict=False))
fig = Figure(figsize=(8, 4), layout="constrained")
ax = fig.add_subplot()
for x, actions in transitions.items():
    for heading, (y, cost) in actions.items():
        (x0, y0), (x1, y1) = where[x], where[y]
        best = (x, y) in on_route
        ax.annotate(
            "",
            xy=(x1, y1),
            xytext=(x0, y0),
            arrowprops=dict(
                arrowstyle="-|>", lw=3 if best else 1, color="C3" if best else "0.5",
                shrinkA=14, shrinkB=14,
            ),
        )  # fmt: skip
        label = dict(fontsize=8, ha="center", va="center", bbox=dict(fc="w", ec="none", pad=1))
        ax.text((x0 + x1) / 2, (y0 + y1) / 2, f"{heading} {cost:g}", **label)
for x, (px, py) in where.items():
    ax.plot(px, py, "o", ms=22, color="C0" if x not in goal else "C2")
    ax.text(px, py, x, ha="center", va="center", color="w", fontweight="bold")
    above = py > 0  # the value above the top row, below the bottom row
    ax.text(px, py + (0.17 if above else -0.2), f"V = {result.value[x]:g}", ha="center")
ax.set_title(f"backward induction: shortest route {' -> '.join(route)}, cost {result.value['a']:g}")
ax.set_xlim(-0.4, 3.4)
ax.set_ylim(-0.4, 1.35)
ax.set_axis_off()
fig.savefig(args.out, dpi=100)
print(f"wrote {args.out}")
