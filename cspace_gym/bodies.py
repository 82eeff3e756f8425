"""Rigid bodies that can occlude a feature (the paper's surface models kappa in K, section
"Domain Models"; used by the occlusion space C6, :mod:`cspace_gym.spaces.occlusion`).

A :class:`Body` keeps its watertight triangle mesh (world frame, mm), used for ray casting,
and a tuple of *convex pieces* whose union covers the body, used for the exact shadow
volumes. Covering is what matters: a line of sight from a point outside the body that
crosses the body crosses its boundary surface, so pieces that cover the boundary give
conservative shadows (never a missed occlusion); how tightly they fit decides how few
free positions are wrongly removed.

Decompositions of a non-convex mesh (``make_body(..., decomposition=...)``):

``"exact"`` (default)
    coacd (approximate convex decomposition, Wei et al. 2022) with :data:`COACD_PARAMS`, then
    *verified*: the mesh vertices, edge midpoints and :data:`COVER_SAMPLES` seeded surface
    samples are tested against the pieces; when some lie outside every piece (coacd's hulls
    are fitted to its own samples and can sit inside the surface by a fraction of a mm),
    every piece is inflated (its facet planes moved outward) by the largest such gap plus
    :data:`COVER_MARGIN`. ``Body.info`` records the inflation and the pieces' excess volume.
    Above :data:`COACD_MAX_FACES` faces the decomposition is not attempted (its cost grows
    with the mesh and its concavity: more than 10 min on a 23 000-triangle plate) and the body
    is treated as ``"triangles"``, which is exact too.
``"triangles"``
    no pieces: the occlusion step casts the shadow of every front-facing triangle that
    survives view-cone culling (:mod:`cspace_gym.spaces.triangle_shadows`): exact for any
    closed mesh, no preprocessing, cost in the triangles near the lines of sight.
``"hull"``
    the convex hull: one piece, conservative, loose for hollow or bent bodies.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import trimesh

from .polytope import Polytope
from .transforms import checked_transform
from .types import ArrayLike, BoolArray, FloatArray

#: coacd parameters for ``decomposition="exact"``. ``threshold`` 0.02 (concavity tolerance,
#: relative to the bounding-box diagonal; default 0.05) so that bent bodies are split at their
#: bends; ``preprocess_mode="off"`` because the input is validated as a watertight volume and
#: coacd's voxel remeshing (resolution 50) would move the surface by up to a voxel;
#: ``seed`` fixed for reproducible pieces; the remaining values are coacd's defaults.
COACD_PARAMS = dict(threshold=0.02, preprocess_mode="off", resolution=2000, mcts_nodes=20,
                    mcts_iterations=150, mcts_max_depth=3, merge=True, max_convex_hull=-1,
                    decimate=False, seed=0)
#: Number of seeded surface samples used to verify that the pieces cover the mesh.
COVER_SAMPLES = 20000
#: Extra outward offset (mm) added to the measured coverage gap when pieces are inflated.
COVER_MARGIN = 1e-3
#: Non-convex meshes with more faces than this are not decomposed by coacd: ``"exact"`` then
#: means ``"triangles"`` (:func:`make_body`).
COACD_MAX_FACES = 2000
#: Above this many faces :meth:`Body.distance` queries trimesh's triangle R-tree.
DISTANCE_TREE_FACES = 2000
#: A mesh is convex when its hull volume exceeds its volume by at most this fraction.
CONVEX_RTOL = 1e-6


@dataclass(frozen=True)
class Body:
    """A rigid body: ``mesh`` (world frame, mm, watertight) and convex ``pieces`` (vertex
    arrays) whose union covers it; ``convex`` when the mesh itself is convex (one piece)."""

    name: str
    mesh: trimesh.Trimesh
    pieces: tuple[np.ndarray, ...]
    convex: bool
    info: dict = field(default_factory=dict, compare=False, repr=False)

    def transformed(self, T: ArrayLike) -> "Body":
        """The same body moved by the rigid transform ``T`` (4x4, applied on the left)."""
        T = checked_transform(f"body {self.name}: transform", T)
        mesh = self.mesh.copy()
        mesh.apply_transform(T)
        pieces = tuple(p @ T[:3, :3].T + T[:3, 3] for p in self.pieces)
        return Body(self.name, mesh, pieces, self.convex, dict(self.info))

    # ------------------------------------------------------------------ cached helpers
    @cached_property
    def piece_polytopes(self) -> tuple[Polytope, ...]:
        """The pieces in halfspace form (qhull)."""
        return tuple(Polytope.from_points(p) for p in self.pieces)

    @cached_property
    def triangle_set(self):
        """The mesh's triangles prepared for view-cone culling
        (:class:`cspace_gym.spaces.triangle_shadows.TriangleSet`)."""
        from .spaces.triangle_shadows import TriangleSet

        return TriangleSet.from_mesh(self.mesh.triangles, self.mesh.face_normals)

    @cached_property
    def intersector(self):
        """trimesh ray intersector on the mesh (embree when available, see
        :func:`ray_intersector`)."""
        return ray_intersector(self.mesh)

    @cached_property
    def bounds(self) -> FloatArray:
        return np.asarray(self.mesh.bounds, float)

    def distance(self, points: ArrayLike) -> FloatArray:
        """Unsigned distance (mm) of points to the mesh surface (exact: per triangle for small
        meshes, through trimesh's R-tree of triangles above :data:`DISTANCE_TREE_FACES`)."""
        p = np.atleast_2d(np.asarray(points, float))
        if len(self.mesh.faces) > DISTANCE_TREE_FACES:
            _, dist, _ = trimesh.proximity.closest_point(self.mesh, p)
            return np.asarray(dist, float)
        tri = self.mesh.triangles
        out = np.empty(len(p))
        for i, x in enumerate(p):
            cp = trimesh.triangles.closest_point(tri, np.broadcast_to(x, (len(tri), 3)))
            out[i] = np.sqrt(np.min(np.sum((cp - x) ** 2, axis=1)))
        return out

    def contains(self, points: ArrayLike) -> BoolArray:
        """Points strictly inside the mesh (ray-parity test through trimesh)."""
        p = np.atleast_2d(np.asarray(points, float))
        return np.asarray(self.mesh.contains(p), bool)

    def carries(self, points: ArrayLike, tol: float) -> BoolArray:
        """Points on (within ``tol`` mm of) or inside the body: the body is the surface they
        lie on, see :mod:`cspace_gym.spaces.occlusion`."""
        p = np.atleast_2d(np.asarray(points, float))
        lo, hi = self.bounds
        near = np.all((p >= lo - tol) & (p <= hi + tol), axis=1)
        out = np.zeros(len(p), bool)
        idx = np.flatnonzero(near)
        if len(idx):
            out[idx] = (self.distance(p[idx]) <= tol) | self.contains(p[idx])
        return out


def ray_intersector(mesh: trimesh.Trimesh):
    """``trimesh.ray.ray_pyembree.RayMeshIntersector`` (embree, ~3 M rays/s); falls back to
    trimesh's pure-numpy intersector with a ``RuntimeWarning`` (about 200x slower)."""
    try:
        from trimesh.ray.ray_pyembree import RayMeshIntersector

        return RayMeshIntersector(mesh)
    except Exception as exc:  # embreex missing or broken
        import warnings

        from trimesh.ray.ray_triangle import RayMeshIntersector as Slow

        warnings.warn(f"embree ray backend unavailable ({exc!r}); using trimesh.ray.ray_triangle "
                      "(about 200x slower, precision differs)", RuntimeWarning, stacklevel=2)
        return Slow(mesh)


def ray_backend(intersector) -> str:
    """Dotted class name of a ray intersector (e.g. ``trimesh.ray.ray_pyembree.RayMeshIntersector``)."""
    cls = type(intersector)
    return f"{cls.__module__}.{cls.__qualname__}"


# ---------------------------------------------------------------------------- construction
def _validate(name: str, mesh) -> trimesh.Trimesh:
    if not isinstance(name, str) or not name:
        raise ValueError(f"body name: must be a non-empty string, got {name!r}")
    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"body {name}: mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise ValueError(f"body {name}: mesh has no faces")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ValueError(f"body {name}: mesh vertices must be finite")
    if not mesh.is_watertight:
        raise ValueError(f"body {name}: mesh is not watertight (open boundary or non-manifold edges)")
    ext = np.asarray(mesh.extents, float)
    scale = float(np.max(ext)) if len(ext) else 0.0
    with np.errstate(invalid="ignore", divide="ignore"):   # trimesh divides by a zero volume
        vol = float(mesh.volume)
    if scale <= 0 or np.min(ext) <= 1e-9 * scale or abs(vol) <= 1e-12 * scale ** 3:
        raise ValueError(f"body {name}: mesh is degenerate (flat or zero volume: extents {ext.tolist()}, "
                         f"volume {vol:.3g} mm^3)")
    if not mesh.is_volume:
        raise ValueError(f"body {name}: mesh is not a valid volume (inconsistent winding or inward normals, "
                         f"volume {vol:.3g} mm^3)")
    return mesh


def _coverage_gap(points: FloatArray, polys: tuple[Polytope, ...]) -> float:
    """Largest over points of the smallest over pieces of the halfspace violation (mm): a
    lower bound of the distance to the union; every piece inflated by it contains all points."""
    worst = np.full(len(points), np.inf)
    for P in polys:
        worst = np.minimum(worst, -P.slack(points))
    return float(max(0.0, worst.max()))


def _coacd_pieces(name: str, mesh: trimesh.Trimesh) -> tuple[list[np.ndarray], dict]:
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32)),
                            **COACD_PARAMS)
    pieces = [np.asarray(v, float) for v, _ in parts if len(v) >= 4]
    if not pieces:
        raise ValueError(f"body {name}: coacd returned no convex pieces")
    polys = tuple(Polytope.from_points(p) for p in pieces)
    rng = np.random.default_rng(0)
    samples, _ = trimesh.sample.sample_surface(mesh, COVER_SAMPLES, seed=rng)
    test = np.vstack([mesh.vertices, mesh.vertices[mesh.edges_unique].mean(axis=1), samples])
    gap = _coverage_gap(test, polys)
    inflation = 0.0
    if gap > 0:
        inflation = gap + COVER_MARGIN
        polys = tuple(Polytope(P.A, P.b + inflation, normalize=False) for P in polys)
        pieces = [P.vertices for P in polys]
        if _coverage_gap(test, polys) > 0:
            raise ValueError(f"body {name}: inflated coacd pieces still do not cover the mesh")
    info = {"coacd": dict(COACD_PARAMS), "coverage_gap_mm": gap, "inflation_mm": inflation,
            "pieces_volume": float(sum(P.volume for P in polys)), "cover_test_points": len(test)}
    return pieces, info


def make_body(name: str, mesh: trimesh.Trimesh, decomposition: str = "exact") -> Body:
    """Validate ``mesh`` (watertight, a volume, finite, not flat) and build its convex pieces.

    A convex mesh is one piece (its hull vertices). A non-convex mesh: ``"exact"`` -> verified
    and, if needed, inflated coacd pieces (``"triangles"`` above :data:`COACD_MAX_FACES`
    faces); ``"triangles"`` -> no pieces, triangle shadows; ``"hull"`` -> its convex hull.
    Raises ``ValueError`` naming the body and the reason."""
    mesh = _validate(name, mesh)
    if decomposition not in ("exact", "hull", "triangles"):
        raise ValueError(f"body {name}: decomposition must be 'exact', 'triangles' or 'hull', got {decomposition!r}")
    hull = mesh.convex_hull
    vol = float(mesh.volume)
    convex = float(hull.volume) - vol <= CONVEX_RTOL * float(hull.volume)
    info = {"decomposition": "convex" if convex else decomposition, "mesh_volume": vol}
    if convex or decomposition == "hull":
        pieces = [np.asarray(hull.vertices, float)]
        info["pieces_volume"] = float(hull.volume)
    elif decomposition == "triangles" or len(mesh.faces) > COACD_MAX_FACES:
        pieces = []
        info.update(decomposition="triangles", faces=len(mesh.faces))
    else:
        pieces, extra = _coacd_pieces(name, mesh)
        info.update(extra)
    return Body(name, mesh, tuple(pieces), bool(convex), info)


# ---------------------------------------------------------------------------- shapes
def icosahedron_mesh(edge: float) -> trimesh.Trimesh:
    """Regular icosahedron centred at the origin with the given edge length (mm)
    (paper kappa1: edge 14.0)."""
    if not edge > 0:
        raise ValueError(f"icosahedron_mesh: edge must be positive, got {edge}")
    m = trimesh.creation.icosahedron()
    m.apply_scale(edge / float(np.mean(m.edges_unique_length)))
    return m


def octahedron_mesh(edge: float) -> trimesh.Trimesh:
    """Regular octahedron centred at the origin with the given edge length (mm)
    (paper kappa2: edge 20.0): vertices at +-edge/sqrt(2) on the axes."""
    if not edge > 0:
        raise ValueError(f"octahedron_mesh: edge must be positive, got {edge}")
    r = edge / np.sqrt(2.0)
    V = np.vstack([np.eye(3), -np.eye(3)]) * r
    return trimesh.convex.convex_hull(V)


def box_mesh(extents: ArrayLike) -> trimesh.Trimesh:
    """Axis-aligned box centred at the origin (mm)."""
    e = np.asarray(extents, float).reshape(3)
    if not np.all(np.isfinite(e)) or np.any(e <= 0):
        raise ValueError(f"box_mesh: extents must be positive, got {e.tolist()}")
    return trimesh.creation.box(e)


#: Convex features thinner than this (mm) get no solid (:func:`feature_body`).
MIN_SOLID_MM = 1e-3


def feature_body(feature) -> Body | None:
    """The solid of a convex 3D feature (its generalising l x l x h block standing on the
    surface, world frame), which occludes the *other* features; None for planar and concave
    features (a pocket lies inside the object). A feature does not occlude itself: the paper
    generalises e.g. a half-sphere by the corners of its bounding block, whose far base corners
    the block itself would always hide."""
    if feature.kind != "convex" or min(feature.length, feature.height) < MIN_SOLID_MM:
        return None  # a block thinner than MIN_SOLID_MM hides nothing measurable
    mesh = box_mesh([feature.length, feature.length, feature.height])
    mesh.apply_translation([0.0, 0.0, feature.height / 2])
    mesh.apply_transform(feature.pose)
    return make_body(f"feature:{feature.name}", mesh)


def occluders_per_feature(features, bodies) -> dict:
    """For each feature name, the bodies that may hide it: ``bodies`` plus the solids of the
    *other* convex features (:func:`feature_body`)."""
    solids = {f.name: feature_body(f) for f in features}
    return {f.name: list(bodies) + [b for n, b in solids.items() if b is not None and n != f.name]
            for f in features}
