"""The maximal feasible subsets of features per orientation of O: a level-wise (apriori)
enumeration with Max-Miner's lookahead (Bayardo 1998) over the joint-space test of
:class:`~.feasible.FeasibilityOracle`, restricted to the maximal cliques of the pairwise
feasibility graph.

Feasibility is monotone (a subset of a feasible set is feasible: its joint space is a
superset), so supersets of infeasible sets are never tested (Agrawal & Srikant 1994), and only
the maximal feasible sets matter for a minimum cover. In particular every pair of a feasible set
is feasible: a feasible set is a clique of the graph whose edges are the feasible pairs, and
every maximal feasible set lies in a maximal clique.
"""
from __future__ import annotations

from itertools import combinations
from typing import Callable

import networkx as nx

from .feasible import MAX_TESTS, FeasibilityOracle, FeasibleSet, PlanningBudgetError, Witness

#: Default budget of maximal cliques of the pairwise graph per orientation.
MAX_CLIQUES = 5_000


def maximal_feasible_sets(oracle: FeasibilityOracle, *, max_tests: int = MAX_TESTS, max_cliques: int = MAX_CLIQUES,
                          progress: Callable[[int, int, int], None] | None = None) -> tuple[list[FeasibleSet], dict]:
    """The maximal feasible sets over all of O, with duplicates and sets contained in another
    rotation's set removed (first rotation kept). Per rotation r of O:

    1. every single feature is tested; then the *root lookahead*: all feasible singles together
       (when feasible, it is the one maximal set of r);
    2. otherwise every pair of feasible singles is tested (hints: the two singles' witnesses),
       which gives the pairwise feasibility graph, and its maximal cliques are listed
       (``networkx.find_cliques``: Bron-Kerbosch with pivoting, Tomita et al. 2006);
    3. per maximal clique not inside a set already found, Max-Miner over the clique's features:
       a node is a feasible *head* and its *tail* (clique features after the head's last one,
       each feasible together with the head). First the lookahead ``head + tail`` is tested:
       when feasible, every set of the subtree is feasible and it is recorded as a maximal
       candidate without enumerating the subtree. Otherwise each child ``head + (f,)`` is
       tested unless it contains a set known to be infeasible (apriori pruning) or lies inside
       a candidate already found (then it is feasible untested); a child's tail keeps only the
       later features whose child was feasible. A head with no feasible child is a maximal
       candidate.

    Every witness found (of a single, a pair, a lookahead or a child) is extended to its
    *closure*: all feasible singles whose own space holds that position. The robot reaches it and
    it lies in each of their spaces, so it certifies the whole closure, which is recorded as a
    candidate; subtrees and tests inside a candidate are then skipped.

    Exact with respect to the joint-space test: each maximal feasible set is a clique, so it lies
    in a maximal clique and is maximal within it; a subtree is skipped only when it lies inside
    a feasible candidate, which then equals any maximal set of the subtree. A set is never
    tested twice (results memoised per rotation). Candidates contained in another are dropped.

    Returns the sets and the counts ``{"levels": [[tested, feasible], ...], "cliques": n}``
    (level k = sets of k + 1 features; a lookahead counts at the level of its size; ``cliques``:
    maximal cliques listed over all rotations).
    ``progress(rotation_done, rotations_total, tests_so_far)`` is called after each rotation.
    Raises :class:`PlanningBudgetError` before the ``max_tests``-th + 1 test, and when one
    rotation's graph has more than ``max_cliques`` maximal cliques."""
    K, m = len(oracle.features), len(oracle.rotations)
    levels: list[list[int]] = []
    found: list[FeasibleSet] = []
    n_cliques = 0

    for r in range(m):
        memo: dict[tuple[int, ...], Witness | None] = {}
        candidates: list[tuple[tuple[int, ...], Witness]] = []
        singles: dict[int, Witness] = {}

        def run(subset, hints=(), r=r, memo=memo, candidates=candidates, singles=singles):
            if subset in memo:
                return memo[subset]
            if oracle.stats["tests"] >= max_tests:
                raise PlanningBudgetError(
                    f"planning: the enumeration needs more than max_tests={max_tests} joint-space tests "
                    f"(at orientation {r + 1} of {m}, subsets of size {len(subset)}); plan fewer features "
                    "or a smaller orientation set, or raise the budget")
            w = oracle.test(r, subset, hints)
            _count(levels, len(subset) - 1, 1, w is not None)
            memo[subset] = w
            if w is not None and len(subset) > 1:
                _add_closure(oracle, w, subset, singles, candidates)
            return w

        for i in range(K):
            w = run((i,))
            if w is not None:
                singles[i] = w
        feats = tuple(sorted(singles))
        for i in feats:
            _add_closure(oracle, singles[i], (i,), singles, candidates)
        if len(feats) == 1:
            candidates.append((feats, singles[feats[0]]))
        elif feats and _covering(candidates, feats) is None:
            w = run(feats, [singles[f].position for f in feats])
            if w is not None:
                candidates.append((feats, w))
            else:
                graph = nx.Graph()
                graph.add_nodes_from(feats)
                infeasible: list[frozenset] = [frozenset(feats)]
                for a, b in combinations(feats, 2):
                    if (_covering(candidates, (a, b)) is not None
                            or run((a, b), [singles[a].position, singles[b].position]) is not None):
                        graph.add_edge(a, b)
                    else:
                        infeasible.append(frozenset((a, b)))
                for c, clique in enumerate(nx.find_cliques(graph)):
                    if c >= max_cliques:
                        raise PlanningBudgetError(
                            f"planning: the pairwise feasibility graph at orientation {r + 1} of {m} has more than "
                            f"max_cliques={max_cliques} maximal cliques; plan fewer features or raise the budget")
                    n_cliques += 1
                    clique = tuple(sorted(clique))
                    if _covering(candidates, clique) is None:
                        _max_miner(run, clique, singles, candidates, infeasible)
        found += [FeasibleSet(r, s, w) for s, w in candidates]
        if progress is not None:
            progress(r + 1, m, oracle.stats["tests"])
    return _drop_dominated(found), {"levels": levels, "cliques": n_cliques}


def _add_closure(oracle: FeasibilityOracle, w: Witness, subset: tuple[int, ...], singles: dict,
                 candidates: list) -> None:
    """Record the witness's closure (every feasible single whose space holds it,
    :meth:`~.feasible.FeasibilityOracle.closure`) as a candidate when it is larger than
    ``subset`` and not inside a candidate already: one test then certifies the whole set."""
    feats, margin = oracle.closure(w, tuple(singles))
    if len(feats) > len(subset) and _covering(candidates, feats) is None:
        candidates.append((feats, Witness(w.rotation, w.position, margin, w.joints_deg)))


def _max_miner(run, clique: tuple[int, ...], singles: dict, candidates: list, infeasible: list) -> None:
    """Max-Miner over the features of ``clique`` (see :func:`maximal_feasible_sets`, step 3),
    appending maximal candidates ``(features, witness)`` to ``candidates``; ``infeasible``
    collects the sets found infeasible (shared by the cliques of one rotation)."""
    groups = [((), clique, None)]
    while groups:
        nxt = []
        for head, tail, w in groups:
            if not tail:
                candidates.append((head, w))
                continue
            full = head + tail
            if _covering(candidates, full) is not None:
                continue                                   # subtree covered by a found set
            cs = frozenset(full)
            if len(tail) > 1 and not any(bad <= cs for bad in infeasible):   # lookahead: the subtree at once
                hints = ([w.position] if w is not None else []) + [singles[f].position for f in tail]
                wf = run(full, hints)
                if wf is not None:
                    candidates.append((full, wf))
                    continue
                infeasible.append(cs)
            elif not head and len(tail) == 1:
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
                    wc = run(child, [w.position, singles[f].position])
                if wc is None:
                    infeasible.append(cs)
                else:
                    ok.append((f, wc))
            if not ok:
                candidates.append((head, w))
            # Max-Miner tail pruning: a child's tail keeps only the features feasible with the head
            nxt += [(head + (f,), tuple(g for g, _ in ok[a + 1:]), wc) for a, (f, wc) in enumerate(ok)]
        groups = nxt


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
