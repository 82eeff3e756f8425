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

Device offsets. The device origin is the position plus an offset; the holes come per offset
entry of :func:`cspace_gym.spaces.occlusion.occlusion_holes`: one distinct offset of an
orientation set (the shadow translated by it: exact), or a certified range's cover (offsets
(k, 3) whose hull grown by eps contains the offset of every orientation of the range). For a
cover the hole is the swept shadow ``shadow - (box + ball(eps))``, box the cover's bounding
box in its principal axes (at most eight corners; the offsets of a rotation range lie on a
thin spherical patch): the qhull hull of the six corners shifted by the box corners, its
facets moved out by eps. It is sound over the whole range and nearly as tight as the cover
(a hole per triangle; the union of the swept triangle shadows is the swept shadow of the body).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..hole_index import SpannedPolytope
from ..polytope import Polytope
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


def culled_triangles(g: FloatArray, ts: TriangleSet, dist: FloatArray, offsets: FloatArray, eps: float,
                     centre: FloatArray, radius: float, region: FloatArray
                     ) -> tuple[np.ndarray, FloatArray, FloatArray, FloatArray]:
    """Of the triangles ``ts`` facing ``g`` at distances ``dist``, those whose shadow, moved
    into positioning-frame coordinates by every device offset of ``offsets`` ((k, 3): the
    device origin is the position plus an offset in ``hull(offsets)`` grown by ``eps``), can
    meet the positioning-frame region: its vertices ``region`` ((m, 3) float) inside the ball
    (``centre``, ``radius``). Returns the kept indices into ``ts``, per kept triangle its
    hole's (5, 3) rows and (5,) offsets in positioning-frame coordinates, and the shadow's
    reach T.

    The rows are ``{x : a_i . x <= b_i + max_k(-a_i . offset_k) + eps}`` for the shadow's rows
    (a_i, b_i): exactly the translated shadow for one offset and eps 0, otherwise a superset
    of ``shadow - (hull(offsets) + ball(eps))`` used for culling only (it can be much larger
    than the swept shadow for a thin triangle, whose nearly parallel side planes move far)."""
    mid = (offsets.min(axis=0) + offsets.max(axis=0)) / 2
    rr = radius + float(np.max(np.linalg.norm(offsets - mid, axis=1))) + eps
    keep = np.flatnonzero(meets_ball(g, ts, centre + mid, rr))
    if len(keep) == 0:
        return keep, np.zeros((0, 5, 3)), np.zeros((0, 5)), np.zeros(0)
    D = float(np.linalg.norm(centre + mid - g))
    reach = np.maximum(1.0, (D + rr) / dist[keep]) * (1 + 1e-6) + 1e-6
    A, b = shadow_rows(g, ts.tri[keep], ts.normals[keep], reach)
    b = b + np.max(-np.einsum("tkc,oc->tko", A, offsets), axis=2) + eps
    # (3) the ball outside one facet, (4) every region vertex outside one facet
    ok = np.min(b - A @ centre, axis=1) >= -radius
    if len(region) and ok.any():
        outside = np.all(np.einsum("tkc,vc->tkv", A[ok], region) > b[ok][:, :, None] + 1e-9, axis=2).any(axis=1)
        ok[np.flatnonzero(ok)[outside]] = False
    return keep[ok], A[ok], b[ok], reach[ok]


def shadow_rows(g: FloatArray, tri: FloatArray, normals: FloatArray, reach: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Halfspaces ``A x <= b`` ((t, 5, 3), (t, 5)) of the truncated shadows of triangles
    ``tri`` (t, 3, 3) with outward ``normals`` facing ``g``, up to parameter ``reach`` (t,):
    row 0 the triangle's plane, row 1 the far cap, rows 2-4 the planes through g and an edge."""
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


def _cover_corners(points: FloatArray) -> FloatArray:
    """At most eight points whose hull contains ``points``: the corners of their bounding box
    in their principal axes (a rotation range's offsets lie on a thin spherical patch, so the
    box adds little: its sagitta); the points themselves when there are at most eight."""
    if len(points) <= 8:
        return points
    m = points.mean(axis=0)
    _, _, Vt = np.linalg.svd(points - m, full_matrices=False)
    local = (points - m) @ Vt.T
    lo, hi = local.min(axis=0), local.max(axis=0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return m + corners @ Vt


def _principal_box(points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The bounding box of ``points`` in their principal axes: (centre (3,), axes (3, 3) as
    rows, half-widths (3,)); its corners are :func:`_cover_corners`."""
    m = points.mean(axis=0)
    _, _, Vt = np.linalg.svd(points - m, full_matrices=False)
    local = (points - m) @ Vt.T
    lo, hi = local.min(axis=0), local.max(axis=0)
    return m + ((lo + hi) / 2) @ Vt, Vt, (hi - lo) / 2


def _swept_box_holes(g: FloatArray, T3: FloatArray, corners: FloatArray, A: FloatArray, off: FloatArray,
                     eps: float) -> list[SpannedPolytope]:
    """``S - (B + ball(eps))`` for every truncated triangle shadow S (triangles ``T3`` (t, 3, 3),
    corners (t, 6, 3), facet normals ``A`` (t, 5, 3)) and B the principal box of the offsets
    ``off``, without a hull per shadow: a facet of the Minkowski sum ``S + (-B)`` is normal to
    a facet of S, a facet of B, or an edge of S and an edge of B (S's edges run along the
    triangle's 3 edges, parallel on both caps, and the 3 lines from g through its corners; B's
    along its 3 axes), so its rows are those 5 + 6 + 2 x 18 directions with the exact support
    ``h_S(n) + h_-B(n)``, and the eps ball moves each unit row by eps (the same set as the
    qhull hull of the shifted corners, a superset of the swept shadow)."""
    c, axes, half = _principal_box(off)
    t = len(T3)
    edges = np.concatenate([np.roll(T3, -1, axis=1) - T3, T3 - g], axis=1)          # (t, 6, 3)
    cross = np.cross(edges[:, :, None, :], axes[None, None, :, :]).reshape(t, 18, 3)
    N = np.concatenate([A, np.broadcast_to(np.vstack([axes, -axes]), (t, 6, 3)), cross, -cross], axis=1)
    nrm = np.linalg.norm(N, axis=2)
    zero = nrm < 1e-12                                   # an edge along a box axis: no facet
    N = np.where(zero[:, :, None], A[:, :1], N / np.where(zero, 1.0, nrm)[:, :, None])
    h = np.max(np.einsum("tnc,tvc->tnv", N, corners), axis=2) - N @ c + np.abs(N @ axes.T) @ half + eps
    ext = _cover_corners(off)
    pts = (corners[:, :, None, :] - ext[None, None]).reshape(t, -1, 3)
    return [SpannedPolytope(N[k], h[k], np.vstack([pts[k] - eps, pts[k] + eps]), normalize=False) for k in range(t)]


def triangle_holes(g: FloatArray, triangles: TriangleSet, offsets: Sequence[tuple[FloatArray, float]],
                   centre: FloatArray, radius: float, region: FloatArray) -> list[SpannedPolytope]:
    """Exact shadow holes of one surface point ``g`` and one body's triangles, in
    positioning-frame coordinates: for each entry ``(offsets (k, 3), eps)`` of device-origin
    offsets (one offset: the shadow translated by it, exact; a certified range's cover: the
    shadow swept over it, see :func:`culled_triangles`). ``centre``, ``radius``, ``region``:
    bounding ball and vertices of the positioning-frame region (the C-space before C6)."""
    front, dist = facing(g, triangles)
    entries = [(np.asarray(o, float).reshape(-1, 3), float(e)) for o, e in offsets]
    if not entries or len(front) == 0:
        return []
    ts = triangles.subset(front)
    # one cone test against a ball around every entry's device-origin region, then per entry
    allo = np.vstack([o for o, _ in entries])
    mid = (allo.min(axis=0) + allo.max(axis=0)) / 2
    spread = float(np.max(np.linalg.norm(allo - mid, axis=1))) + max(e for _, e in entries)
    near = np.flatnonzero(meets_ball(g, ts, centre + mid, radius + spread))
    ts, dist = ts.subset(near), dist[near]
    holes = []
    for off, eps in entries:
        idx, A, b, reach = culled_triangles(g, ts, dist, off, eps, centre, radius, region)
        if len(idx) == 0:
            continue
        T3 = ts.tri[idx]
        corners = np.concatenate([T3, g + reach[:, None, None] * (T3 - g)], axis=1)   # (t, 6, 3)
        if len(off) == 1 and eps == 0.0:                 # a translated shadow: exact
            holes += [SpannedPolytope(A[k], b[k], corners[k] - off[0], normalize=False) for k in range(len(idx))]
            continue
        if len(off) > 8:                                 # swept over the cover's principal box, grown by eps
            holes += _swept_box_holes(g, T3, corners, A, off, eps)
            continue
        for k in range(len(idx)):                        # swept: hull of the shifted corners, grown by eps
            H = Polytope.from_points((corners[k][:, None, :] - off[None]).reshape(-1, 3))
            V = H.vertices
            holes.append(SpannedPolytope(H.A, H.b + eps, np.vstack([V - eps, V + eps]), normalize=False))
    return holes
