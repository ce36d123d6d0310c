"""Exact dynamic programming: the lecture's road network (Table 3-1) and small MDPs."""

import math
import random

import pytest

from nmpc.ocp.dp import backward_induction, follow_policy, road_network, value_iteration

# Table 3-1: minimum cost to reach h and optimal heading at each intersection.
TABLE_3_1 = {
    "g": (2, "N"),
    "f": (5, "E"),
    "e": (7, "S"),
    "d": (10, "E"),
    "c": (8, "E"),
    "b": (17, "E"),
    "a": (18, "E"),
    "h": (0, None),
}


def test_road_network_matches_table_3_1():
    result = backward_induction(*road_network())
    assert result.value == {x: v for x, (v, _) in TABLE_3_1.items()}
    assert result.policy == {x: u for x, (_, u) in TABLE_3_1.items()}


def test_road_network_optimal_route_from_a():
    transitions, goal = road_network()
    result = backward_induction(transitions, goal)
    path = follow_policy(transitions, result.policy, "a")
    assert path == ["a", "d", "e", "f", "g", "h"]
    cost = sum(transitions[x][result.policy[x]][1] for x in path[:-1])
    assert cost == result.value["a"] == 18


def test_unreachable_states_get_inf_and_no_action():
    transitions, goal = road_network()
    transitions = {**transitions, "z": {"N": ("y", 1.0)}, "w": {}}
    result = backward_induction(transitions, goal)
    for x in ("w", "y", "z"):
        assert result.value[x] == math.inf
        assert result.policy[x] is None
    assert result.value["a"] == 18


@pytest.mark.parametrize("first", ["up", "down"])
def test_ties_pick_first_declared_action(first):
    second = {"up": "down", "down": "up"}[first]
    edges = {"up": ("m1", 1.0), "down": ("m2", 2.0)}
    transitions = {
        "s": {first: edges[first], second: edges[second]},
        "m1": {"E": ("g", 2.0)},
        "m2": {"E": ("g", 1.0)},
    }
    result = backward_induction(transitions, {"g"})
    assert result.value["s"] == 3.0
    assert result.policy["s"] == first


def test_zero_cost_cycle_policy_still_reaches_goal():
    # y ties between the zero-cost loop back to x (declared first) and the goal edge.
    transitions = {"x": {"go": ("y", 0.0)}, "y": {"back": ("x", 0.0), "exit": ("g", 1.0)}}
    result = backward_induction(transitions, {"g"})
    assert result.value == {"x": 1.0, "y": 1.0, "g": 0.0}
    assert result.policy["y"] == "exit"
    assert follow_policy(transitions, result.policy, "x") == ["x", "y", "g"]


def test_terminal_costs_choose_between_goals():
    transitions = {"s": {"A": ("g1", 1.0), "B": ("g2", 10.0)}, "g1": {"loop": ("s", 0.0)}}
    result = backward_induction(transitions, {"g1", "g2"}, terminal_cost={"g1": 5.0})
    assert result.value == {"s": 6.0, "g1": 5.0, "g2": 0.0}
    assert result.policy == {"s": "A", "g1": None, "g2": None}


def test_random_cyclic_graph_satisfies_bellman_equation():
    rng = random.Random(0)
    n = 40
    transitions = {
        i: {k: (rng.randrange(n), rng.uniform(0.1, 5.0)) for k in range(rng.randint(0, 3))}
        for i in range(n)
    }
    goal = {0, 1}
    result = backward_induction(transitions, goal)
    V = result.value
    assert any(math.isinf(v) for v in V.values()) and sum(map(math.isfinite, V.values())) > 10
    for x, actions in transitions.items():
        if x in goal:
            continue
        best = min((c + V[y] for y, c in actions.values()), default=math.inf)
        assert V[x] == pytest.approx(best, rel=1e-12)
        if math.isfinite(V[x]):
            path = follow_policy(transitions, result.policy, x)
            assert path[-1] in goal
            cost = sum(transitions[s][result.policy[s]][1] for s in path[:-1])
            assert cost == pytest.approx(V[x], rel=1e-12)


def test_backward_induction_rejects_bad_input():
    transitions, goal = road_network()
    with pytest.raises(TypeError, match="collection of states"):
        backward_induction(transitions, "h")
    with pytest.raises(ValueError, match="at least one"):
        backward_induction(transitions, set())
    with pytest.raises(ValueError, match="non-goal"):
        backward_induction(transitions, goal, terminal_cost={"a": 1.0})
    with pytest.raises(ValueError, match="must be >= 0"):
        backward_induction({"a": {"E": ("h", -1.0)}}, goal)


def test_value_iteration_matches_closed_form():
    # 'stay' costs 1 forever: 1 / (1 - gamma); 'go' reaches terminal t w.p. 1/2 at cost 2:
    # V = 2 + gamma V / 2 = 2 / (1 - gamma / 2).
    gamma = 0.9
    mdp = {"s": {"stay": [(1.0, "s", 1.0)], "go": [(0.5, "s", 2.0), (0.5, "t", 2.0)]}, "t": {}}
    result = value_iteration(mdp, gamma)
    # value iteration stops at its tolerance: measured 8.1e-11 from the closed form
    assert result.value["s"] == pytest.approx(2 / (1 - gamma / 2), abs=1e-9)
    assert result.value["t"] == 0.0
    assert result.policy == {"s": "go", "t": None}
    cheap = {"s": {"stay": [(1.0, "s", 0.1)], "go": mdp["s"]["go"]}, "t": {}}
    assert value_iteration(cheap, gamma).policy["s"] == "stay"  # 0.1 / 0.1 = 1 < 3.64


def test_value_iteration_rejects_bad_input():
    with pytest.raises(ValueError, match="gamma"):
        value_iteration({"s": {}}, 1.0)
    with pytest.raises(ValueError, match="sum to"):
        value_iteration({"s": {"a": [(0.5, "s", 1.0)]}}, 0.5)
    with pytest.raises(ValueError, match="not a state"):
        value_iteration({"s": {"a": [(1.0, "q", 1.0)]}}, 0.5)
