"""Set cover over the feasible sets: the exact minimum (integer programme, HiGHS), its
LP-relaxation lower bound, and the two baselines.

Minimum cover (the set-cover problem, NP-hard; Danner & Kavraki 2002 cover first, then tour):

    min  sum_j x_j   s.t.  A x >= 1,  x_j in {0, 1},   A[i, j] = 1 when set j acquires feature i

solved with :func:`scipy.optimize.milp` (HiGHS branch and bound) over the coverable features.
The optimum is exact *for the orientation set O* (and the feasible sets found over it); the
LP relaxation (x_j in [0, 1]) gives the lower bound ``ceil(LP)``. Greedy set cover (take the set
that acquires the most uncovered features, ties to the lowest index) is within H(K) ~ ln K + 1
of the optimum (Johnson 1974; Chvatal 1979); one viewpoint per feature is the seed paper's way.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp

#: MILP statuses reported by :func:`min_cover`.
STATUSES = ("optimal", "time_limit", "infeasible")


@dataclass(frozen=True)
class Cover:
    """``chosen``: indices of the sets in the cover (sorted); ``count``; ``lower_bound``:
    ceil of the LP relaxation (with a time limit: the larger of that and HiGHS's dual bound);
    ``lp_value``: the LP relaxation's optimum; ``status``: one of :data:`STATUSES`."""

    chosen: tuple[int, ...]
    count: int
    lower_bound: int
    lp_value: float
    status: str


def incidence_matrix(sets: Sequence[Sequence[int]], features: Sequence[int]) -> np.ndarray:
    """(len(features), len(sets)) 0/1 matrix: A[i, j] = 1 when set j holds features[i]."""
    row = {f: i for i, f in enumerate(features)}
    A = np.zeros((len(features), len(sets)))
    for j, s in enumerate(sets):
        for f in s:
            if f in row:
                A[row[f], j] = 1.0
    return A


def min_cover(sets: Sequence[Sequence[int]], features: Sequence[int], *, time_limit: float = 60.0) -> Cover:
    """Exact minimum cover of ``features`` by ``sets`` (module docstring). ``status``:
    ``optimal``; ``time_limit`` (the best cover HiGHS found, or the greedy cover when it found
    none yet, and the bound); ``infeasible`` when
    some feature is in no set or no feature is given (then ``chosen`` is empty)."""
    if not time_limit > 0:
        raise ValueError(f"planning: time_limit must be positive (seconds), got {time_limit}")
    A = incidence_matrix(sets, features)
    if len(features) == 0 or np.any(A.sum(axis=1) == 0):
        return Cover((), 0, 0, 0.0, "infeasible")
    n = A.shape[1]
    c = np.ones(n)
    cons = LinearConstraint(A, lb=np.ones(len(features)), ub=np.inf)
    lp = milp(c, constraints=cons, bounds=Bounds(0, 1), integrality=np.zeros(n))
    lp_value = float(lp.fun)
    res = milp(c, constraints=cons, bounds=Bounds(0, 1), integrality=np.ones(n),
               options={"time_limit": float(time_limit)})
    bound = math.ceil(lp_value - 1e-6)
    if res.x is None:
        if res.status == 2:
            return Cover((), 0, bound, lp_value, "infeasible")
        # time limit before any integer solution: fall back to the greedy cover, still a cover
        chosen = greedy_cover(sets, features)
        return Cover(chosen, len(chosen), bound, lp_value, "time_limit")
    chosen = tuple(int(j) for j in np.flatnonzero(res.x > 0.5))
    if res.status == 0:
        return Cover(chosen, len(chosen), bound, lp_value, "optimal")
    dual = getattr(res, "mip_dual_bound", None)
    if dual is not None and np.isfinite(dual):
        bound = max(bound, math.ceil(float(dual) - 1e-6))
    return Cover(chosen, len(chosen), bound, lp_value, "time_limit")


def greedy_cover(sets: Sequence[Sequence[int]], features: Sequence[int]) -> tuple[int, ...]:
    """Greedy set cover of the coverable ``features`` (ties: lowest set index); sorted indices."""
    todo = set(features) & set().union(*[set(s) for s in sets]) if sets else set()
    chosen = []
    while todo:
        gains = [len(todo & set(s)) for s in sets]
        j = int(np.argmax(gains))
        chosen.append(j)
        todo -= set(sets[j])
    return tuple(sorted(chosen))
