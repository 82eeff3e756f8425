"""The paper's scaling vectors (Eq. V-CV3, V-Scaling, V-SUM): C-spaces whose vertices are the
C1 vertices moved by per-vertex deltas, kept to compare with the exact spaces.

Deltas act on the 8 frustum vertices in the device frame, each component towards the
frustum's interior; the scaled frustum is then reflected through the feature origin and
placed with the sensor orientation (homeomorphism, Alg. 2), as the paper computes them.

Vertex numbering (paper table "Scaling factors"). The table is consistent with the exact
space only with this numbering: k = 1..4 on the +y side, 5..8 on the -y side, and on each
side 1 = (-x, near), 2 = (+x, near), 3 = (+x, far), 4 = (-x, far)
(:func:`paper_vertex_order`). The text for 3D features calls k = 1, 2, 5, 6 the "back"
vertices and scales them by the feature height; with the table's numbering those are on the
near plane, which cannot be right for a pocket (its bottom is farther away). We read
"back" as the far plane, which makes the pocket rule exact; see ``tests/test_scaling.py``
and the README for where the paper's rules and the exact spaces differ:
* C3, null rotation, rotation about z, about x, about y (2D features): identical;
* C3, 3D pocket at null rotation: identical; 3D convex feature: the paper's front-vertex
  lateral delta h tan(fov/2) is not needed -- conservative (a strict subset);
* C4 with one delta per axis for all vertices: *not* conservative -- the far vertices keep
  positions that leave the frustum under a depth error (the exact erosion moves them by an
  extra 2 e_z tan(fov/2) laterally).
"""
from __future__ import annotations

import numpy as np

from ..cspace import CSpace
from ..feature import Feature
from ..frustum import Frustum
from ..polytope import Polytope
from ..sensor import Sensor
from ..types import ArrayLike, FloatArray
from .viewing import frame_geometry


def paper_vertex_order() -> np.ndarray:
    """Index into :attr:`Frustum.vertices` (8-vertex frustum) of the paper's k = 1..8."""
    # our order: near (-x-y, +x-y, +x+y, -x+y) = 0..3, far = 4..7
    return np.array([3, 2, 6, 7, 0, 1, 5, 4])


def _eight(frustum: Frustum) -> FloatArray:
    V = frustum.vertices
    return V if len(V) == 8 else V[[0, 1, 2, 3, 8, 9, 10, 11]]


def _apply_deltas(frustum: Frustum, deltas: FloatArray) -> FloatArray:
    """Move each frustum vertex by |delta| towards the interior (paper k order -> ours)."""
    V = _eight(frustum).copy()
    order = paper_vertex_order()
    d = np.zeros((8, 3))
    d[order] = deltas
    sx, sy = np.sign(V[:, 0]), np.sign(V[:, 1])
    sz = np.where(np.arange(8) < 4, -1.0, 1.0)  # near vertices move away, far ones closer
    return V - np.column_stack([sx, sy, sz]) * d


def _space_from_frustum_vertices(sensor, device, frame, point, rotation, V, label) -> CSpace:
    geo = frame_geometry(sensor, device, frame)
    R_d = np.asarray(rotation, float) @ geo.R_ref_P @ geo.R_P_d
    positions = np.asarray(point, float) - (V + geo.c) @ R_d.T   # reflection through the feature
    R_P = np.asarray(rotation, float) @ geo.R_ref_P
    return CSpace(Polytope.from_points(positions), R_P, geo.frame, label, meta={"method": "scaling"})


def c3_deltas(frustum: Frustum, feature: Feature, euler_rel: ArrayLike) -> FloatArray:
    """(8, 3) paper deltas in k order for a single-axis relative rotation (alpha_z, beta_y,
    gamma_x), or the 3D-feature rule at null rotation."""
    a, b, g = np.asarray(euler_rel, float)
    if np.count_nonzero([a, b, g]) > 1:
        raise ValueError("c3_scaling: the paper's scaling vectors cover rotations about one axis only, "
                         f"got (alpha_z, beta_y, gamma_x) = {(a, b, g)}")
    l, h = feature.length, feature.height
    tx, ty = (np.tan(np.radians(v) / 2) for v in frustum.fov)
    d = np.full((8, 3), [l / 2, l / 2, 0.0])
    if feature.kind != "planar":
        if a or b or g:
            raise ValueError("c3_scaling: the paper's 3D-feature deltas hold for the null rotation only")
        full = [h * tx + l / 2, h * ty + l / 2, h]
        back = [2, 3, 6, 7]  # far plane: k = 3, 4, 7, 8 in the table's numbering (front: k = 1, 2, 5, 6)
        if feature.kind == "concave":
            d[back] = full
        else:
            d[:] = full
            d[back, 2] = 0.0
        return d
    if a:
        f = l / 2 * (np.cos(np.radians(abs(a))) + np.sin(np.radians(abs(a))))
        return np.full((8, 3), [f, f, 0.0])
    if b:
        rz, rx = l / 2 * np.sin(np.radians(abs(b))), l / 2 * np.cos(np.radians(abs(b)))
        sx, sxy = 2 * rz * tx, 2 * rz * ty
        lam, sig = rx - sx, rx + sx
        dx = [lam, rx, sig, rx] if b < 0 else [rx, lam, rx, sig]
        dy = [l / 2, l / 2, l / 2 + sxy, l / 2 + sxy]
        return np.array([[dx[i % 4], dy[i % 4], rz] for i in range(8)])
    if g:
        rz, ry = l / 2 * np.sin(np.radians(abs(g))), l / 2 * np.cos(np.radians(abs(g)))
        sy, syx = 2 * rz * ty, 2 * rz * tx
        lam, sig = ry - sy, ry + sy
        dy = [lam, lam, ry, ry, ry, ry, sig, sig] if g < 0 else [ry, ry, sig, sig, lam, lam, ry, ry]
        dx = [l / 2, l / 2, l / 2 + syx, l / 2 + syx] * 2
        return np.array([[dx[i], dy[i], rz] for i in range(8)])
    return d


def c3_scaling(sensor: Sensor, feature: Feature, euler_rel: ArrayLike, *, device: str | None = None,
               frame: str | None = None) -> CSpace:
    """Paper C3 by scaling vectors for a rotation ``euler_rel`` relative to the feature's null
    orientation (null rotation, rotation about one axis, or a 3D feature at null rotation)."""
    from ..orientation import world_rotations

    device = sensor.reference if device is None else device
    fr = sensor.device(device).frustum
    V = _apply_deltas(fr, c3_deltas(fr, feature, euler_rel))
    R = world_rotations(feature.rotation, [euler_rel])[0]
    return _space_from_frustum_vertices(sensor, device, frame, feature.position, R, V, "C3 (scaling)")


def c4_scaling(sensor: Sensor, point: ArrayLike, rotation: ArrayLike, error: ArrayLike, *,
               device: str | None = None, frame: str | None = None) -> CSpace:
    """Paper C4: every vertex moved by the kinematic error per axis (V_k - Delta(eps))."""
    device = sensor.reference if device is None else device
    fr = sensor.device(device).frustum
    V = _apply_deltas(fr, np.broadcast_to(np.asarray(error, float), (8, 3)))
    return _space_from_frustum_vertices(sensor, device, frame, point, rotation, V, "C4 (scaling)")


def c5_scaling(sensor: Sensor, point: ArrayLike, rotation: ArrayLike, *, device: str | None = None,
               frame: str | None = None) -> CSpace:
    """Paper C5: vertices moved along the frustum edges onto the depth limits."""
    device = sensor.reference if device is None else device
    dev = sensor.device(device)
    V = _eight(dev.frustum)
    lo, hi = dev.depth_limits or (None, None)
    z0 = max(dev.frustum.near, lo if lo is not None else -np.inf)
    z1 = min(dev.frustum.far, hi if hi is not None else np.inf)
    if not z0 < z1:
        raise ValueError(f"c5_scaling: depth limits of {device} leave no depth range inside the frustum")
    near, far = V[:4], V[4:]
    at = lambda z: near + (far - near) * ((z - near[:, 2:]) / (far[:, 2:] - near[:, 2:]))  # noqa: E731
    return _space_from_frustum_vertices(sensor, device, frame, point, rotation, np.vstack([at(z0), at(z1)]),
                                        "C5 (scaling)")
