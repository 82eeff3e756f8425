"""Exact occlusion by large non-convex bodies: shadows of view-cone-culled triangles (C6).

A convex decomposition does not scale to machined parts (coacd did not finish in 10 min on a
23 000-triangle plate). This module needs none. A line of sight [g, o] from a surface point g
outside a closed body to a device origin o outside it that passes through the body's interior
*enters* the body through a triangle whose outward normal faces g (n . (g - a) > 0). So the
occluded origins are exactly the union, over those front-facing triangles, of the triangles'
shadows ``{g + t (q - g) : q in triangle, t >= 1}`` (up to lines of sight that only graze the
surface, a set of measure zero). Each shadow, truncated at ``t <= T``, is a convex frustum with
five facets written down directly (no qhull): the triangle's plane, the three planes through g
and an edge, and the far cap; T is chosen as in :mod:`cspace_gym.spaces.occlusion` so that
every shadow point inside the bounding ball of the device-origin region has ``t <= T``.

View-cone culling (vectorised over all triangles): a triangle is kept only when (1) it faces
g, (2) the ball of device origins reaches beyond its plane and the cone from g through its
bounding sphere can meet that ball, (3)
the ball is not entirely outside one of its shadow's facets and (4) no shadow facet has every
vertex of the region (the C-space before C6, moved to the device) outside it. Tests (3)-(4)
are a partial separating-axis test: they drop only shadows that miss the region, so the holes
are still exact; what remains is what the ray-casting tests check.

Identical holes are made once: device settings with the same origin offset (every orientation
of the positioning frame's own device) share their shadows.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..hole_index import SpannedPolytope
from ..types import FloatArray

#: A triangle within this distance (mm) of the plane through g is seen edge-on: no shadow
#: (its neighbours' shadows cover the lines of sight through its edges).
EDGE_ON_MM = 1e-9


def unique_offsets(offsets: Sequence[FloatArray]) -> FloatArray:
    """(k, 3) distinct device-origin offsets (rounded to 1e-9 mm), first occurrence order."""
    off = np.asarray(offsets, float).reshape(-1, 3)
    _, idx = np.unique(np.round(off, 9), axis=0, return_index=True)
    return off[np.sort(idx)]


@dataclass(frozen=True)
class TriangleSet:
    """A body's triangles with what the culling needs, computed once per body.

    Attributes:
        tri: (n, 3, 3) float triangles; normals: (n, 3) float outward unit normals;
        offset: (n,) float ``normal . first vertex``; centre, radius: (n, 3), (n,) float
        bounding sphere of each triangle (centroid, farthest vertex).
    """

    tri: FloatArray
    normals: FloatArray
    offset: FloatArray
    centre: FloatArray
    radius: FloatArray

    @classmethod
    def from_mesh(cls, triangles: FloatArray, normals: FloatArray) -> "TriangleSet":
        tri = np.asarray(triangles, float).reshape(-1, 3, 3)
        nrm = np.asarray(normals, float).reshape(-1, 3)
        m = tri.mean(axis=1)
        return cls(tri, nrm, np.einsum("ij,ij->i", nrm, tri[:, 0]), m,
                   np.max(np.linalg.norm(tri - m[:, None], axis=2), axis=1))

    def subset(self, idx: np.ndarray) -> "TriangleSet":
        return TriangleSet(self.tri[idx], self.normals[idx], self.offset[idx], self.centre[idx], self.radius[idx])


def meets_ball(g: FloatArray, ts: TriangleSet, centre: FloatArray, radius: float) -> np.ndarray:
    """Mask of triangles whose shadow from g can meet the ball (centre, radius): the ball
    reaches beyond the triangle's plane (the shadow's side) and the cone from g through the
    triangle's bounding sphere, beyond it, meets the ball."""
    beyond = ts.normals @ centre - ts.offset <= radius
    u = centre - g
    D = float(np.linalg.norm(u))
    if D <= radius:
        return beyond
    e = ts.centre - g
    E = np.linalg.norm(e, axis=1)
    Es = np.maximum(E, 1e-300)
    ang = np.arccos(np.clip((e @ u) / (D * Es), -1, 1))
    return beyond & ((E <= ts.radius) | ((E - ts.radius <= D + radius) &
                                         (ang <= np.arcsin(min(1.0, radius / D))
                                          + np.arcsin(np.minimum(1.0, ts.radius / Es)) + 1e-9)))


def facing(g: FloatArray, ts: TriangleSet) -> tuple[np.ndarray, FloatArray]:
    """Indices of the triangles facing ``g`` (farther than EDGE_ON_MM from their plane on
    the outward side) and those distances."""
    d = ts.normals @ g - ts.offset
    idx = np.flatnonzero(d > EDGE_ON_MM)
    return idx, d[idx]


def culled_triangles(g: FloatArray, ts: TriangleSet, dist: FloatArray, centre: FloatArray, radius: float,
                     region: FloatArray) -> tuple[np.ndarray, FloatArray, FloatArray, FloatArray]:
    """Of the triangles ``ts`` facing ``g`` at distances ``dist``, those whose shadow can meet
    the device-origin region: its vertices ``region`` ((k, 3) float) inside the ball
    (``centre``, ``radius``). Returns the kept indices into ``ts`` and, per kept triangle,
    its shadow's (5, 3) rows, (5,) offsets and its reach T (see the module doc)."""
    keep = np.flatnonzero(meets_ball(g, ts, centre, radius))
    if len(keep) == 0:
        return keep, np.zeros((0, 5, 3)), np.zeros((0, 5)), np.zeros(0)
    D = float(np.linalg.norm(centre - g))
    reach = np.maximum(1.0, (D + radius) / dist[keep]) * (1 + 1e-6) + 1e-6
    A, b = shadow_rows(g, ts.tri[keep], ts.normals[keep], reach)
    # (3) the ball outside one facet, (4) every region vertex outside one facet
    ok = np.min(b - A @ centre, axis=1) >= -radius
    if len(region) and ok.any():
        outside = np.all(np.einsum("tkc,vc->tkv", A[ok], region) > b[ok][:, :, None] + 1e-9, axis=2).any(axis=1)
        ok[np.flatnonzero(ok)[outside]] = False
    return keep[ok], A[ok], b[ok], reach[ok]


def shadow_rows(g: FloatArray, tri: FloatArray, normals: FloatArray, reach: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Halfspaces ``A x <= b`` ((t, 5, 3), (t, 5)) of the truncated shadows of triangles
    ``tri`` (t, 3, 3) with outward ``normals`` facing ``g``, up to parameter ``reach`` (t,)."""
    t = len(tri)
    A = np.empty((t, 5, 3))
    b = np.empty((t, 5))
    a0 = tri[:, 0]
    A[:, 0] = normals                                    # beyond the triangle's plane (t >= 1)
    b[:, 0] = np.einsum("ij,ij->i", normals, a0)
    far = g + reach[:, None] * (a0 - g)                  # the far cap (t <= reach), parallel to it
    A[:, 1] = -normals
    b[:, 1] = -np.einsum("ij,ij->i", normals, far)
    for k in range(3):                                   # planes through g and each edge
        p, q, r = tri[:, k] - g, tri[:, (k + 1) % 3] - g, tri[:, (k + 2) % 3] - g
        w = np.cross(p, q)
        w *= np.where(np.einsum("ij,ij->i", w, r) > 0, -1.0, 1.0)[:, None]
        A[:, 2 + k] = w
        b[:, 2 + k] = w @ g
    nrm = np.linalg.norm(A, axis=2)
    return A / nrm[:, :, None], b / nrm


def triangle_holes(g: FloatArray, triangles: TriangleSet, offsets: Sequence[FloatArray], centre: FloatArray,
                   radius: float, region: FloatArray) -> list[SpannedPolytope]:
    """Exact shadow holes of one surface point ``g`` and one body's triangles, one set per
    distinct device-origin offset, in positioning-frame coordinates (``shadow - offset``).
    ``centre``, ``radius``, ``region``: bounding ball and vertices of the positioning-frame
    region (the C-space before C6)."""
    front, dist = facing(g, triangles)
    offs = unique_offsets(offsets)
    ts = triangles.subset(front)
    # one cone test against the ball around every offset's ball, then per offset on the rest
    mid = (offs.min(axis=0) + offs.max(axis=0)) / 2
    spread = float(np.max(np.linalg.norm(offs - mid, axis=1)))
    near = np.flatnonzero(meets_ball(g, ts, centre + mid, radius + spread))
    ts, dist = ts.subset(near), dist[near]
    holes = []
    for off in offs:
        idx, A, b, reach = culled_triangles(g, ts, dist, centre + off, radius, region + off)
        if len(idx) == 0:
            continue
        b = b - np.einsum("tkc,c->tk", A, off)
        T3 = ts.tri[idx]
        corners = np.concatenate([T3, g + reach[:, None, None] * (T3 - g)], axis=1) - off
        holes += [SpannedPolytope(A[k], b[k], corners[k], normalize=False) for k in range(len(idx))]
    return holes
