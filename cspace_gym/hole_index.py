"""A spatial index over the convex holes of a C-space (the shadows of Eq. CV6-Difference).

A C-space with occlusion is a convex part minus thousands of convex holes. Testing every
point against every hole costs ``points x holes x rows``. Here each hole's axis-aligned box
(clipped to the convex part's box) is registered in the cells of a grid over that box that
the hole itself touches: first the cells of a :data:`COARSE` grid that its box overlaps,
then, level by level, the eight children of each registered cell that are not entirely
outside one of the hole's halfspaces, down to :data:`FINEST` cells per axis or until the
registrations would pass :data:`MAX_REGISTRATIONS_PER_HOLE` per hole (an octree built
breadth-first, all numpy). A long slanted shadow thus registers the cells along it, not its
whole bounding box. A point looks up its cell, keeps the holes whose box contains it, and
only those (point, hole) pairs are tested against the hole's halfspaces, padded to a common
row count so that the test is one vectorised product per chunk of pairs.

Why not an R-tree: ``rtree`` (libspatialindex) 1.4's bulk point query ``intersection_v`` took
48 us per point on 10^4 boxes here (4.8 s for 10^5 points), the grid lookup well under 1 us.
The answer is identical to the plain loop over holes (tested); only the work is smaller.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .polytope import Polytope
from .types import BoolArray, FloatArray

#: (point, hole) pairs tested per vectorised chunk (bounds the memory: pairs x rows x 3 floats).
PAIR_CHUNK = 100_000
#: Cells per axis of the first grid and of the finest one (powers of two).
COARSE, FINEST = 8, 128
#: Refinement stops before the (cell, hole) registrations pass this many per hole (plus 10^5).
MAX_REGISTRATIONS_PER_HOLE = 64
#: Rows of a hole used when testing whether a cell touches it.
TEST_ROWS = 12
_CHILDREN = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], np.int64)


class SpannedPolytope(Polytope):
    """A convex polytope in halfspace form that also keeps the points it is the hull of
    (``points``, (k, 3) float), e.g. a shadow built from its corners: its box is known
    without a qhull call."""

    def __init__(self, A, b, points, *, normalize: bool = True):
        super().__init__(A, b, normalize=normalize)
        self.points: FloatArray = np.asarray(points, float).reshape(-1, 3)

    def translate(self, t) -> "SpannedPolytope":
        t = np.asarray(t, float)
        return SpannedPolytope(self.A, self.b + self.A @ t, self.points + t, normalize=False)


def _corners(hole: Polytope) -> FloatArray:
    """Points whose hull is ``hole``: its spanning points, or its vertices (one qhull call,
    cached on the polytope)."""
    return hole.points if isinstance(hole, SpannedPolytope) else hole.vertices


class HoleIndex:
    """Grid of the cells each hole touches, and the holes' halfspaces padded to ``(h, rows, 3)``.

    Arguments:
        holes: the convex holes.
        lo, hi: (3,) box of the convex part (a hole's box is clipped to it; a hole whose
            clipped box is empty can never remove a point of the space and is dropped).
    """

    def __init__(self, holes: Sequence[Polytope], lo: FloatArray, hi: FloatArray):
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        self.n_holes = len(holes)
        corners = [_corners(h) for h in holes]
        nv = np.array([len(c) for c in corners], np.int64)
        nonempty = np.flatnonzero(nv > 0)
        mins = np.full((len(holes), 3), np.inf)
        maxs = np.full((len(holes), 3), -np.inf)
        if len(nonempty):
            V = np.concatenate([corners[i] for i in nonempty])
            at = np.concatenate([[0], np.cumsum(nv[nonempty])[:-1]])
            mins[nonempty] = np.maximum(np.minimum.reduceat(V, at, axis=0), lo)
            maxs[nonempty] = np.minimum(np.maximum.reduceat(V, at, axis=0), hi)
        keep = np.flatnonzero(np.all(mins <= maxs, axis=1))
        self.kept = keep
        nr = np.array([len(holes[i].A) for i in keep], np.int64)
        rows = int(nr.max()) if len(keep) else 1
        A = np.zeros((len(keep), rows, 3))
        b = np.full((len(keep), rows), np.inf)
        if len(keep):
            which = np.repeat(np.arange(len(keep)), nr)
            row = np.arange(nr.sum()) - np.repeat(np.cumsum(nr) - nr, nr)
            A[which, row] = np.concatenate([holes[i].A for i in keep])
            b[which, row] = np.concatenate([holes[i].b for i in keep])
        self.A, self.b = A, b
        # the cell test uses at most TEST_ROWS rows per hole, spread over its rows: any subset
        # of a hole's halfspaces contains the hole, so the registrations stay a superset
        pick = np.minimum((np.arange(min(rows, TEST_ROWS))[None, :] * np.maximum(nr, 1)[:, None]) //
                          min(rows, TEST_ROWS), np.maximum(nr, 1)[:, None] - 1) if len(keep) else np.zeros((0, 1), int)
        self.A_test = np.take_along_axis(A, pick[:, :, None], axis=1)
        self.b_test = np.take_along_axis(b, pick, axis=1)
        self.mins, self.maxs = mins[keep], maxs[keep]
        self.lo, self.hi, span = lo, hi, np.maximum(hi - lo, 1e-9)
        limit = MAX_REGISTRATIONS_PER_HOLE * len(keep) + 100_000
        # level 0: every cell of a coarse grid that the hole's box overlaps
        shape = np.full(3, COARSE, np.int64)
        c0, c1 = self._cells(self.mins, shape), self._cells(self.maxs, shape)
        per = np.prod(c1 - c0 + 1, axis=1)
        hole = np.repeat(np.arange(len(keep)), per)
        local = np.arange(per.sum()) - np.repeat(np.cumsum(per) - per, per)
        ext = np.repeat(c1 - c0 + 1, per, axis=0)
        ijk = np.repeat(c0, per, axis=0) + np.stack([local % ext[:, 0], (local // ext[:, 0]) % ext[:, 1],
                                                     local // (ext[:, 0] * ext[:, 1])], axis=1)
        ijk, hole = self._touching(ijk, hole, shape)
        # refine: a pair whose hole spans more than two cells on some axis is split into the
        # child cells that still touch the hole; the others settle at this level
        self.levels = []                     # (shape, sorted keys, holes by key)
        while True:
            size = (self.hi - self.lo) / shape
            big = np.any(self.maxs[hole] - self.mins[hole] > 2 * size, axis=1)
            if shape[0] >= FINEST or not big.any() or 8 * int(big.sum()) > 4 * limit:
                big[:] = False                   # finest, nothing to split, or surely over the limit
            else:
                kids = (ijk[big][:, None, :] * 2 + _CHILDREN[None]).reshape(-1, 3)
                kid_hole = np.repeat(hole[big], 8)
                kids, kid_hole = self._touching(kids, kid_hole, shape * 2)
                if len(kids) + (~big).sum() + self._registered() > limit:
                    big[:] = False
            self._settle(shape, ijk[~big], hole[~big])
            if not big.any():
                break
            ijk, hole, shape = kids, kid_hole, shape * 2
        self.registrations = self._registered()

    def _registered(self) -> int:
        return int(sum(len(k) for _, k, _ in self.levels))

    def _settle(self, shape, ijk, hole) -> None:
        if len(ijk):
            key = self._key(ijk, shape)
            order = np.argsort(key)
            self.levels.append((shape, key[order], hole[order]))

    def _touching(self, ijk: np.ndarray, hole: np.ndarray, shape: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (cell, hole) pairs whose cell meets the hole's box and, for a hole more than
        two cells long on some axis, is not entirely outside one of its halfspaces (a cell
        box is outside ``a . x <= b`` when ``a . centre - |a| . half > b``)."""
        size = (self.hi - self.lo) / shape
        c = self.lo + (ijk + 0.5) * size
        keep = np.all((c + size / 2 >= self.mins[hole]) & (c - size / 2 <= self.maxs[hole]), axis=1)
        big = np.flatnonzero(keep & np.any(self.maxs[hole] - self.mins[hole] > 2 * size, axis=1))
        for s in range(0, len(big), PAIR_CHUNK):
            k = big[s:s + PAIR_CHUNK]
            A = self.A_test[hole[k]]
            reach = np.einsum("krc,kc->kr", A, c[k]) - np.abs(A) @ (size / 2)
            keep[k] = np.all(reach <= self.b_test[hole[k]] + 1e-9, axis=1)
        return ijk[keep], hole[keep]

    def _cells(self, x: FloatArray, shape: np.ndarray) -> np.ndarray:
        span = np.maximum(self.hi - self.lo, 1e-9)
        return np.clip(np.floor((x - self.lo) / span * shape).astype(np.int64), 0, shape - 1)

    @staticmethod
    def _key(ijk: np.ndarray, shape: np.ndarray) -> np.ndarray:
        return (ijk[:, 0] * shape[1] + ijk[:, 1]) * shape[2] + ijk[:, 2]

    def pairs(self, points: FloatArray) -> tuple[np.ndarray, np.ndarray]:
        """(point index, hole row) of every hole whose box contains the point and that is
        registered in the point's cell (one lookup per refinement level)."""
        p = np.atleast_2d(np.asarray(points, float))
        out_i, out_j = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
        for shape, keys, holes in self.levels:
            key = self._key(self._cells(p, shape), shape)
            start = np.searchsorted(keys, key, "left")
            count = np.searchsorted(keys, key, "right") - start
            pi = np.repeat(np.arange(len(p)), count)
            hj = holes[np.repeat(start, count) + np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)]
            inbox = np.all((p[pi] >= self.mins[hj]) & (p[pi] <= self.maxs[hj]), axis=1)
            out_i.append(pi[inbox])
            out_j.append(hj[inbox])
        return np.concatenate(out_i), np.concatenate(out_j)

    def inside_any(self, points: FloatArray, shrink: float = 0.0) -> BoolArray:
        """True where a point lies in some hole, each closed hole shrunk by ``shrink`` >= 0 mm
        (its halfspace slack at the point is at least ``shrink``)."""
        if not shrink >= 0:
            raise ValueError(f"HoleIndex.inside_any: shrink must be >= 0 mm, got {shrink}")
        p = np.atleast_2d(np.asarray(points, float))
        out = np.zeros(len(p), bool)
        pi, hj = self.pairs(p)
        for s in range(0, len(pi), PAIR_CHUNK):
            i, j = pi[s:s + PAIR_CHUNK], hj[s:s + PAIR_CHUNK]
            slack = np.min(self.b[j] - np.einsum("krc,kc->kr", self.A[j], p[i]), axis=1)
            out[i[slack >= shrink]] = True
        return out
