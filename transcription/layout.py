"""The optimal-control structure of an NLP, as structure-exploiting solvers take it.

Fatrop and HPIPM solve problems of the form

    stage k = 0..K:  variables [x_k; u_k],   x_{k+1} - F_k(x_k, u_k) = 0   (k < K),
                     path constraints G_k(x_k, u_k) within bounds,   cost sum_k f_k(x_k, u_k),

with the constraints of each stage ordered dynamics first. A transcription's stages (its
'nlp.stages') have this form when each stage starts with its node state, every stage but the
last holds the gap constraints to the next node state, and nothing couples two stages
otherwise (a free final time does; single shooting has no node states). The layout is the
row permutation of g that puts each stage's gap rows first, with the stage dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .nlp import NLP


class LayoutError(ValueError):
    """The NLP does not have the stage structure a solver needs."""


@dataclass(frozen=True)
class StageLayout:
    """'perm': g rows in solver order (each stage's gap rows first); per stage the number
    of states 'nx', other variables 'nu' and other constraints 'ng'."""

    perm: np.ndarray
    nx: list[int]
    nu: list[int]
    ng: list[int]

    @property
    def N(self) -> int:
        return len(self.nx) - 1


def stage_layout(nlp: NLP, solver: str) -> StageLayout:
    """The stage layout of 'nlp', or a LayoutError saying which stage breaks it and why."""

    def fail(why: str) -> LayoutError:
        return LayoutError(
            f"{solver} needs a stage-wise NLP (each stage's node state first, gap constraints "
            f"to the next node, no coupling between stages); {nlp.method!r} on "
            f"{nlp.prob.name!r} {why}. Use multiple_shooting or collocation with a fixed horizon."
        )

    if nlp.T_index is not None:
        raise fail("has a free final time, a variable every stage depends on")
    perm, nx, nu, ng = [], [], [], []
    K = len(nlp.stages) - 1
    for k, st in enumerate(nlp.stages):
        w_slots = [s for s in nlp.w_slots if st.w.start <= s.index[0] < st.w.stop]
        g_slots = [s for s in nlp.g_slots if st.g.start <= s.index[0] < st.g.stop]
        if not w_slots or w_slots[0].kind != "x" or w_slots[0].index[0] != st.w.start:
            raise fail(f"has no node state at the start of stage {k}")
        gap = [s for s in g_slots if s.kind == "gap"]
        rest = [s for s in g_slots if s.kind != "gap"]
        n_gap = sum(s.index.size for s in gap)
        if k < K and n_gap != nlp.x_scale.size:
            raise fail(f"has {n_gap} gap rows in stage {k}, not one per state")
        if k == K and n_gap:
            raise fail("has gap constraints in its last stage")
        perm += [s.index for s in gap] + [s.index for s in rest]
        nx.append(w_slots[0].index.size)
        nu.append(st.w.stop - st.w.start - nx[-1])
        ng.append(sum(s.index.size for s in rest))
    layout = StageLayout(
        np.concatenate(perm) if perm else np.zeros(0, int), nx, nu, [int(n) for n in ng]
    )
    _check_coupling(nlp, layout, fail)
    return layout


def _check_coupling(nlp: NLP, layout: StageLayout, fail) -> None:
    """Each stage's rows may depend only on its own variables, gap rows also on the next
    node state (with an identity block there)."""
    J = ca.jacobian_sparsity(nlp.g, nlp.w)
    rows, cols = (np.asarray(v) for v in J.get_triplet())
    stage_of_col = np.zeros(nlp.nw, dtype=int)
    stage_of_row = np.zeros(nlp.ng, dtype=int)
    gap_row = np.zeros(nlp.ng, dtype=bool)
    for k, st in enumerate(nlp.stages):
        stage_of_col[st.w] = k
        stage_of_row[st.g] = k
    for s in nlp.g_slots:
        gap_row[s.index] = s.kind == "gap"
    ks, kc = stage_of_row[rows], stage_of_col[cols]
    own = kc == ks
    ahead = (kc == ks + 1) & gap_row[rows]
    if ahead.any():
        offset = cols[ahead] - np.array([st.w.start for st in nlp.stages])[kc[ahead]]
        first_gap = {}
        for s in nlp.g_slots:
            if s.kind == "gap":
                first_gap.setdefault(stage_of_row[s.index[0]], s.index[0])
        gap_start = np.array([first_gap[k] for k in ks[ahead]])
        diagonal = offset == rows[ahead] - gap_start
        if not diagonal.all():
            bad = int(rows[ahead][~diagonal][0])
            raise fail(f"has a gap row ({bad}) that is not x_next - F(x, u)")
    bad = ~(own | ahead)
    if bad.any():
        r, c = int(rows[bad][0]), int(cols[bad][0])
        raise fail(
            f"couples stage {stage_of_row[r]} (constraint row {r}) with stage "
            f"{stage_of_col[c]} (variable {c})"
        )
