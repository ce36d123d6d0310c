"""Exact dynamic programming on finite state and action sets.

Deterministic shortest paths to a goal set (the lecture's backward induction, Bellman's
equation ``V(x) = min_a L(x, a) + V(f(x, a))`` with ``V = E`` on the goal) and value
iteration for discounted Markov decision processes. States and actions are any hashable
objects; actions are tried in the order in which they are declared.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import count

import numpy as np
import scipy.sparse as sp

State = Hashable
Action = Hashable
Transitions = Mapping[State, Mapping[Action, tuple[State, float]]]
StochasticTransitions = Mapping[State, Mapping[Action, Sequence[tuple[float, State, float]]]]


@dataclass(frozen=True)
class DPResult:
    """Value function and optimal policy of a finite problem.

    ``value[x]`` is the optimal cost-to-go (``inf`` if no action sequence reaches the goal)
    and ``policy[x]`` the optimal action, ``None`` for goal, terminal and unreachable states.
    """

    value: dict[State, float]
    policy: dict[State, Action | None]


def _is_tie(q: float, best: float, rtol: float) -> bool:
    """``q`` counts as minimal if ``q <= best + rtol * max(1, |best|)``."""
    return q <= best + rtol * max(1.0, abs(best))


def backward_induction(
    transitions: Transitions,
    goal: Iterable[State],
    terminal_cost: Mapping[State, float] | None = None,
    rtol: float = 1e-12,
) -> DPResult:
    """Backward induction ``V(x) = min_a L(x, a) + V(f(x, a))``, ``V(x) = E(x)`` on the goal.

    ``transitions[x][a] = (f(x, a), L(x, a))`` with finite or infinite costs ``L >= 0``;
    states that only appear as successors have no actions. Goal states are absorbing: their
    value is ``E(x)`` (``terminal_cost``, missing entries 0) and their actions are ignored.

    The backward sweep from the goal is done Dijkstra-style on the reversed graph: states
    are settled in nondecreasing ``V``, so general graphs (cycles included) are solved
    exactly in ``O(E log S)``; nonnegative costs are required for this ordering.

    Tie rule: ``u(x)`` is the first action in declaration order whose Bellman value is
    within ``rtol * max(1, |V(x)|)`` of ``V(x)`` and whose successor was settled before
    ``x``. The second condition only matters for zero-cost edges; it guarantees that
    following the policy reaches the goal.
    """
    if isinstance(goal, (str, bytes)) or not isinstance(goal, Iterable):
        raise TypeError(f"goal must be a collection of states such as {{{goal!r}}}")
    goals = list(dict.fromkeys(goal))  # keeps the caller's order: deterministic settling
    goal = set(goals)
    if not goal:
        raise ValueError("goal must contain at least one state")
    terminal_cost = dict(terminal_cost or {})
    if not set(terminal_cost) <= goal:
        raise ValueError(f"terminal_cost given for non-goal states {set(terminal_cost) - goal}")

    predecessors: dict[State, list[tuple[State, float]]] = {}
    for x, actions in transitions.items():
        for a, (y, cost) in actions.items():
            if not cost >= 0:
                raise ValueError(f"cost of action {a!r} in state {x!r} is {cost}, must be >= 0")
            predecessors.setdefault(y, []).append((x, cost))

    value: dict[State, float] = {}
    order: dict[State, int] = {}
    tiebreak = count()
    heap = [(float(terminal_cost.get(g, 0.0)), next(tiebreak), g) for g in goals]
    heapq.heapify(heap)
    while heap:
        v, _, y = heapq.heappop(heap)
        if y in order:
            continue
        order[y] = len(order)
        value[y] = v
        for x, cost in predecessors.get(y, ()):
            if x not in order and x not in goal:
                heapq.heappush(heap, (v + cost, next(tiebreak), x))

    states = list(dict.fromkeys([*transitions, *predecessors, *goals]))
    policy: dict[State, Action | None] = dict.fromkeys(states)
    for x in states:
        value.setdefault(x, math.inf)
        if x in goal or math.isinf(value[x]):
            continue
        policy[x] = next(
            a
            for a, (y, cost) in transitions[x].items()
            if order.get(y, math.inf) < order[x] and _is_tie(cost + value[y], value[x], rtol)
        )
    return DPResult(value=value, policy=policy)


def follow_policy(
    transitions: Transitions, policy: Mapping[State, Action | None], start: State
) -> list[State]:
    """States visited from ``start`` under ``x_{k+1} = f(x_k, u(x_k))`` until ``u = None``."""
    path = [start]
    while (a := policy.get(path[-1])) is not None:
        path.append(transitions[path[-1]][a][0])
        if len(path) > len(policy) + 1:
            raise ValueError(f"policy cycles from {start!r}: {path}")
    return path


def value_iteration(
    transitions: StochasticTransitions,
    gamma: float,
    tol: float = 1e-10,
    max_iter: int = 100_000,
    rtol: float = 1e-12,
) -> DPResult:
    """Value iteration ``V(x) = min_a sum_i p_i [c_i + gamma V(y_i)]`` for a discounted MDP.

    ``transitions[x][a] = [(p_1, y_1, c_1), ...]`` lists the outcomes of action ``a`` in
    state ``x`` (probabilities summing to 1, successors must be keys of ``transitions``);
    states without actions are terminal with ``V = 0``. The Bellman operator is a
    ``gamma``-contraction for ``0 <= gamma < 1``; iteration stops when the sup-norm update
    is below ``tol``. Ties: first action in declaration order within ``rtol`` (see
    ``backward_induction``).
    """
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"gamma must be in [0, 1), got {gamma}")
    states = list(transitions)
    index = {x: i for i, x in enumerate(states)}
    pairs: list[tuple[State, Action]] = []
    rows, cols, probs, costs = [], [], [], []
    for x, actions in transitions.items():
        for a, outcomes in actions.items():
            total = 0.0
            for p, y, c in outcomes:
                if y not in index:
                    raise ValueError(f"successor {y!r} of ({x!r}, {a!r}) is not a state")
                if p < 0:
                    raise ValueError(f"negative probability {p} for ({x!r}, {a!r})")
                rows.append(len(pairs))
                cols.append(index[y])
                probs.append(p)
                costs.append(p * c)
                total += p
            if not math.isclose(total, 1.0, abs_tol=1e-9):
                raise ValueError(f"probabilities of ({x!r}, {a!r}) sum to {total}, not 1")
            pairs.append((x, a))

    n_pairs = len(pairs)
    P = sp.csr_matrix((probs, (rows, cols)), shape=(n_pairs, len(states)))
    c = np.bincount(rows, weights=costs, minlength=n_pairs)
    owner = np.array([index[x] for x, _ in pairs], dtype=int)
    active = np.unique(owner)
    starts = np.searchsorted(owner, active)

    def bellman(V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Q-values of all (state, action) pairs and their minimum per state."""
        Q = c + gamma * (P @ V)
        best = np.zeros_like(V)
        if n_pairs:
            best[active] = np.minimum.reduceat(Q, starts)
        return Q, best

    V = np.zeros(len(states))
    for _ in range(max_iter):
        _, V_new = bellman(V)
        done = np.max(np.abs(V_new - V), initial=0.0) < tol
        V = V_new
        if done:
            break
    else:
        raise RuntimeError(f"value iteration did not converge in {max_iter} iterations")

    Q, best = bellman(V)
    policy: dict[State, Action | None] = dict.fromkeys(states)
    decided: set[State] = set()
    for (x, a), q in zip(pairs, Q, strict=True):
        if x not in decided and _is_tie(q, best[index[x]], rtol):
            policy[x] = a
            decided.add(x)
    return DPResult(value={x: float(V[i]) for i, x in enumerate(states)}, policy=policy)


def road_network() -> tuple[dict[str, dict[str, tuple[str, float]]], set[str]]:
    """The lecture's road-network exercise (Table 3-1): ``(transitions, goal)``.

    Intersections ``a``..``h``, actions are headings ``N``/``S``/``E``/``W`` and costs the
    travel costs on the edges; the goal is ``h``. ``backward_induction(*road_network())``
    reproduces the table: V = a 18, b 17, c 8, d 10, e 7, f 5, g 2, h 0.
    """
    transitions = {
        "a": {"E": ("d", 8.0), "S": ("b", 5.0)},
        "b": {"E": ("c", 9.0)},
        "c": {"N": ("d", 5.0), "E": ("f", 3.0)},
        "d": {"E": ("e", 3.0)},
        "e": {"E": ("h", 8.0), "S": ("f", 2.0)},
        "f": {"E": ("g", 3.0)},
        "g": {"N": ("h", 2.0)},
        "h": {},
    }
    return transitions, {"h"}
