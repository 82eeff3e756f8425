"""Meshes for C-spaces: the only place that builds manifold3d solids.

Convex parts are meshed from their qhull hull (scipy), not with manifold3d's ``hull_points``,
which can return inverted faces on coplanar clusters (elalish/manifold #1785). Every solid fed
to a Boolean is checked to be a valid manifold with positive volume, so that a silently empty
result (trimesh #2156) cannot happen unnoticed.
"""
from __future__ import annotations

import manifold3d
import numpy as np

from .polytope import Polytope
from .types import FloatArray


def to_manifold(vertices: FloatArray, faces: np.ndarray, what: str = "mesh") -> manifold3d.Manifold:
    """A manifold3d solid (double precision) from an outward-oriented triangle mesh."""
    mesh = manifold3d.Mesh64(vert_properties=np.ascontiguousarray(vertices, dtype=np.float64),
                             tri_verts=np.ascontiguousarray(faces, dtype=np.uint64))
    solid = manifold3d.Manifold(mesh)
    if solid.status() != manifold3d.Error.NoError:
        raise ValueError(f"{what}: not a valid closed manifold ({solid.status()})")
    if len(faces) and solid.volume() <= 0:
        raise ValueError(f"{what}: mesh has non-positive volume (inverted normals?)")
    return solid


def polytope_manifold(poly: Polytope, what: str = "polytope") -> manifold3d.Manifold:
    if poly.is_empty:
        return manifold3d.Manifold()
    V, F = poly.triangles
    return to_manifold(V, F, what)


def from_manifold(solid: manifold3d.Manifold) -> tuple[FloatArray, np.ndarray]:
    m = solid.to_mesh64()
    return np.asarray(m.vert_properties)[:, :3].copy(), np.asarray(m.tri_verts).astype(np.int64)


def _bounds_box(poly: Polytope, pad: float = 1.0) -> Polytope:
    V = poly.vertices
    return Polytope.box(V.min(0) - pad, V.max(0) + pad)


def cspace_mesh(space) -> tuple[FloatArray, np.ndarray]:
    """Mesh of ``(convex ∩ regions) \\ union(holes)``; holes are first truncated to the convex part's
    bounding box so that unbounded-looking shadows stay small."""
    if space.convex.is_empty:
        return np.zeros((0, 3)), np.zeros((0, 3), int)
    base = polytope_manifold(space.convex, f"{space.label} convex part")
    if space.regions:
        parts = [base] + [r.to_manifold(space.convex) for r in space.regions]
        base = manifold3d.Manifold.batch_boolean(parts, manifold3d.OpType.Intersect)
    if not space.holes:
        return from_manifold(base)
    box = _bounds_box(space.convex)
    cut = [polytope_manifold(h.intersect(box), f"{space.label} hole {i}") for i, h in enumerate(space.holes)]
    cut = [c for c in cut if not c.is_empty()]
    if cut:
        base = manifold3d.Manifold.batch_boolean([base] + cut, manifold3d.OpType.Subtract)
    return from_manifold(base)


def mesh_volume(vertices: FloatArray, faces: np.ndarray) -> float:
    """Signed volume of a closed outward-oriented triangle mesh (divergence theorem)."""
    if len(faces) == 0:
        return 0.0
    t = vertices[faces]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)
