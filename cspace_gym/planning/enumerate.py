"""The maximal feasible subsets of features per orientation of O: a level-wise (apriori)
enumeration with Max-Miner's lookahead (Bayardo 1998) over the joint-space test of
:class:`~.feasible.FeasibilityOracle`.

Feasibility is monotone (a subset of a feasible set is feasible: its joint space is a
superset), so supersets of infeasible sets are never tested (Agrawal & Srikant 1994), and only
the maximal feasible sets matter for a minimum cover.
"""
from __future__ import annotations

from typing import Callable

from .feasible import MAX_TESTS, FeasibilityOracle, FeasibleSet, PlanningBudgetError, Witness


def maximal_feasible_sets(oracle: FeasibilityOracle, *, max_tests: int = MAX_TESTS,
                          progress: Callable[[int, int, int], None] | None = None) -> tuple[list[FeasibleSet], dict]:
    """Level-wise enumeration per rotation of O; the maximal feasible sets over all of O with
    duplicates and sets contained in another rotation's set removed (first rotation kept).

    Per rotation it is Max-Miner (Bayardo 1998), the apriori level-wise search with lookahead:
    a node of level k is a feasible *head* of k features and its *tail* (features after the
    head's last one, each feasible together with the head). First the lookahead
    ``head + tail`` is tested: when feasible, every set of the subtree is feasible and it is
    recorded as a maximal candidate without enumerating the subtree. Otherwise each child
    ``head + (f,)`` is tested unless it contains a set known to be infeasible (apriori pruning
    of supersets) or lies inside a candidate already found (then it is feasible untested); a
    child's tail keeps only the later features whose child was feasible (a feature infeasible
    with the head is infeasible with every superset of it). A head with no feasible child is a
    maximal candidate. Candidates contained in another are dropped.

    Returns the sets and per-level counts ``{"levels": [[tested, feasible], ...]}`` (level k =
    sets of k + 1 features; a lookahead counts at the level of its size).
    ``progress(rotation_done, rotations_total, tests_so_far)`` is called after each rotation.
    Raises :class:`PlanningBudgetError` before the ``max_tests``-th + 1 test."""
    K, m = len(oracle.features), len(oracle.rotations)
    levels: list[list[int]] = []
    found: list[FeasibleSet] = []

    def run(r, subset, hints=()):
        if oracle.stats["tests"] >= max_tests:
            raise PlanningBudgetError(
                f"planning: the enumeration needs more than max_tests={max_tests} joint-space tests "
                f"(at orientation {r + 1} of {m}, subsets of size {len(subset)}); plan fewer features "
                "or a smaller orientation set, or raise the budget")
        w = oracle.test(r, subset, hints)
        _count(levels, len(subset) - 1, 1, w is not None)
        return w

    for r in range(m):
        singles = {}
        for i in range(K):
            w = run(r, (i,))
            if w is not None:
                singles[i] = w
        infeasible: list[frozenset] = []
        candidates: list[tuple[tuple[int, ...], Witness]] = []
        groups = [((), tuple(sorted(singles)), None)] if singles else []
        while groups:
            nxt = []
            for head, tail, w in groups:
                if not tail:
                    candidates.append((head, w))
                    continue
                full = head + tail
                if _covering(candidates, full) is not None:
                    continue                                   # subtree covered by a found set
                if len(tail) > 1:                              # lookahead: the whole subtree at once
                    hints = ([w.position] if w is not None else []) + [singles[f].position for f in tail]
                    wf = run(r, full, hints)
                    if wf is not None:
                        candidates.append((full, wf))
                        continue
                    infeasible.append(frozenset(full))
                elif not head:
                    candidates.append(((tail[0],), singles[tail[0]]))
                    continue
                ok = []
                for f in tail:
                    child = head + (f,)
                    if not head:
                        ok.append((f, singles[f]))
                        continue
                    cs = frozenset(child)
                    if any(bad <= cs for bad in infeasible):
                        continue                               # apriori: a subset is infeasible
                    wc = _covering(candidates, child)
                    if wc is None:
                        wc = run(r, child, [w.position, singles[f].position])
                    if wc is None:
                        infeasible.append(cs)
                    else:
                        ok.append((f, wc))
                if not ok:
                    candidates.append((head, w))
                # Max-Miner tail pruning: a child's tail keeps only the features feasible with the head
                nxt += [(head + (f,), tuple(g for g, _ in ok[a + 1:]), wc) for a, (f, wc) in enumerate(ok)]
            groups = nxt
        found += [FeasibleSet(r, s, w) for s, w in candidates]
        if progress is not None:
            progress(r + 1, m, oracle.stats["tests"])
    return _drop_dominated(found), {"levels": levels}


def _covering(candidates, subset) -> Witness | None:
    """The witness of a found set containing ``subset`` (it is a witness for the subset too)."""
    ss = set(subset)
    for c, w in candidates:
        if ss <= set(c):
            return w
    return None


def _count(levels, k, n_tested, n_feasible):
    while len(levels) <= k:
        levels.append([0, 0])
    levels[k][0] += int(n_tested)
    levels[k][1] += int(n_feasible)


def _drop_dominated(sets: list[FeasibleSet]) -> list[FeasibleSet]:
    """Sets not contained in another set (an equal set: the first one is kept)."""
    keep = []
    fs = [frozenset(s.features) for s in sets]
    for i, s in enumerate(fs):
        if any((s < t) or (s == t and j < i) for j, t in enumerate(fs) if j != i):
            continue
        keep.append(sets[i])
    return keep
