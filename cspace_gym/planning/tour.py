"""Ordering the viewpoints: a closed tour from the home configuration through every viewpoint
and back, minimising joint-space travel.

Distance between two joint vectors: ``max_j |q_j - q'_j|`` in degrees (the largest joint
excursion: with synchronised joint motion at equal speed it is proportional to the move time).
Each viewpoint uses the IK configuration its planner chose (the branch nearest home).

* ``held-karp`` (exact, up to :data:`EXACT_MAX` viewpoints): the dynamic programme of Held &
  Karp (1962) over subsets, O(k^2 2^k).
* ``nearest-neighbour+2-opt`` (beyond): a nearest-neighbour tour from home improved by 2-opt
  segment reversals (Croes 1958) until no reversal shortens it; a heuristic, no optimality claim.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import ArrayLike, FloatArray

#: Largest number of viewpoints ordered by the exact dynamic programme.
EXACT_MAX = 12
#: Bound on 2-opt improvement passes (each pass is O(k^2)).
MAX_2OPT_PASSES = 1000


@dataclass(frozen=True)
class Tour:
    """``order``: viewpoint indices in visiting order (home first and last, implied);
    ``joint_travel_deg``: total travel; ``method``: ``held-karp``, ``nearest-neighbour+2-opt``
    or ``trivial`` (no viewpoint)."""

    order: tuple[int, ...]
    joint_travel_deg: float
    method: str


def joint_distance(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """max_j |a_j - b_j| (deg), broadcast over leading axes."""
    return np.max(np.abs(np.asarray(a, float) - np.asarray(b, float)), axis=-1)


def _length(D: FloatArray, order) -> float:
    path = [0] + [i + 1 for i in order] + [0]
    return float(sum(D[a, b] for a, b in zip(path[:-1], path[1:])))


def plan_tour(joints: ArrayLike, home: ArrayLike) -> Tour:
    """The tour through viewpoints with joint vectors ``joints`` (k, 6) from ``home`` (6,)."""
    q = np.asarray(joints, float).reshape(-1, 6)
    h = np.asarray(home, float).reshape(6)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(h))):
        raise ValueError("planning tour: joint vectors must be finite (every viewpoint needs its IK configuration)")
    k = len(q)
    if k == 0:
        return Tour((), 0.0, "trivial")
    nodes = np.vstack([h, q])
    D = joint_distance(nodes[:, None], nodes[None])
    if k <= EXACT_MAX:
        order = _held_karp(D)
        method = "held-karp"
    else:
        order = _two_opt(D, _nearest_neighbour(D))
        method = "nearest-neighbour+2-opt"
    return Tour(tuple(order), _length(D, order), method)


def _held_karp(D: FloatArray) -> list[int]:
    """Exact closed tour from node 0 through nodes 1..k (returns viewpoint indices 0..k-1)."""
    k = len(D) - 1
    full = 1 << k
    dp = np.full((full, k), np.inf)
    parent = np.full((full, k), -1, dtype=np.int64)
    for j in range(k):
        dp[1 << j, j] = D[0, j + 1]
    Dv = D[1:, 1:]
    for mask in range(1, full):
        row = dp[mask]
        if not np.isfinite(row).any():
            continue
        # extend to every j not in mask: dp[mask | 1<<j, j] = min_i dp[mask, i] + D[i, j]
        cost = row[:, None] + Dv                      # (i, j)
        best_i = np.argmin(cost, axis=0)
        best = cost[best_i, np.arange(k)]
        for j in range(k):
            if mask & (1 << j):
                continue
            nm = mask | (1 << j)
            if best[j] < dp[nm, j]:
                dp[nm, j] = best[j]
                parent[nm, j] = best_i[j]
    last = int(np.argmin(dp[full - 1] + D[1:, 0]))
    order, mask = [], full - 1
    while last >= 0:
        order.append(last)
        prev = int(parent[mask, last])
        mask ^= 1 << last
        last = prev
    return order[::-1]


def _nearest_neighbour(D: FloatArray) -> list[int]:
    k = len(D) - 1
    todo, cur, order = set(range(1, k + 1)), 0, []
    while todo:
        nxt = min(todo, key=lambda j: (D[cur, j], j))
        order.append(nxt - 1)
        todo.remove(nxt)
        cur = nxt
    return order


def _two_opt(D: FloatArray, order: list[int]) -> list[int]:
    path = [0] + [i + 1 for i in order] + [0]
    for _ in range(MAX_2OPT_PASSES):
        improved = False
        for a in range(1, len(path) - 2):
            for b in range(a + 1, len(path) - 1):
                delta = (D[path[a - 1], path[b]] + D[path[a], path[b + 1]]
                         - D[path[a - 1], path[a]] - D[path[b], path[b + 1]])
                if delta < -1e-9:
                    path[a:b + 1] = path[a:b + 1][::-1]
                    improved = True
        if not improved:
            break
    return [i - 1 for i in path[1:-1]]
