"""The machined plate of the built-in ``machined`` scene: a realistic-scale part, generated.

A 360 x 260 x 40 mm plate (object frame: top face at z = 0, centred in x and y) with six
cylindrical pockets and one rounded rectangular pocket, three cylindrical bosses, a rib, a
25 deg chamfer along the +x edge and twelve through holes, built with manifold3d Booleans
from cylinders of :data:`SEGMENTS` segments (a real CAD export tessellates this finely).
The construction is deterministic (no random choice, fixed segment counts): the same mesh,
to the bit, on every call; :func:`plate_mesh` caches it per process. The scene's features
(``cspace_gym/scenes/machined.yaml``) lie on its faces: pocket floors (planar and concave
pocket features), boss tops, the top face, the rib and the chamfer;
``tests/test_machined.py`` checks every surface point against the mesh.
"""
from __future__ import annotations

from functools import lru_cache

import manifold3d
import numpy as np
import trimesh

#: Segments of every cylinder (pockets, bosses, holes).
SEGMENTS = 256
#: Plate extents (mm): x, y, thickness.
PLATE = (360.0, 260.0, 40.0)
#: Cylindrical pockets: (x, y, radius, depth) in mm.
POCKETS = ((-120.0, -70.0, 25.0, 15.0), (-120.0, 60.0, 20.0, 10.0), (-50.0, -80.0, 18.0, 12.0),
           (40.0, 80.0, 22.0, 18.0), (110.0, -75.0, 25.0, 12.0), (10.0, -10.0, 30.0, 8.0))
#: Rounded rectangular pocket: (x, y, length, width, corner radius, depth).
RECT_POCKET = (-45.0, 45.0, 60.0, 36.0, 6.0, 10.0)
#: Bosses on the top face: (x, y, radius, height).
BOSSES = ((80.0, 10.0, 16.0, 15.0), (-140.0, -5.0, 14.0, 12.0), (125.0, 60.0, 15.0, 20.0))
#: Rib on the top face: (x_min, x_max, y_min, y_max, height).
RIB = (-110.0, 50.0, 108.0, 116.0, 20.0)
#: Chamfer along the +x edge: starts at x = CHAMFER_X on the top face, slope in degrees.
CHAMFER_X, CHAMFER_DEG = 150.0, 25.0
#: Through holes: (x, y, radius).
HOLES = tuple((x, y, 5.0) for x in (-165.0, -60.0, 60.0) for y in (-115.0, 120.0)) + \
        tuple((x, y, 4.0) for x in (-165.0, 0.0) for y in (-40.0, 20.0)) + ((100.0, 40.0, 4.0), (-10.0, 90.0, 4.0))


def _cyl(x: float, y: float, r: float, z0: float, z1: float) -> manifold3d.Manifold:
    return manifold3d.Manifold.cylinder(z1 - z0, r, r, SEGMENTS).translate((x, y, z0))


def _box(lo, hi) -> manifold3d.Manifold:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return manifold3d.Manifold.cube(tuple(hi - lo)).translate(tuple(lo))


def plate_manifold() -> manifold3d.Manifold:
    """The plate as a manifold3d solid (object frame, mm)."""
    X, Y, Z = PLATE
    part = _box((-X / 2, -Y / 2, -Z), (X / 2, Y / 2, 0.0))
    cuts = [_cyl(x, y, r, -d, 1.0) for x, y, r, d in POCKETS]
    x, y, L, W, rc, d = RECT_POCKET
    corners = [_cyl(x + sx * (L / 2 - rc), y + sy * (W / 2 - rc), rc, -d, 1.0) for sx in (-1, 1) for sy in (-1, 1)]
    cuts.append(manifold3d.Manifold.batch_hull(corners))
    cuts += [_cyl(x, y, r, -Z - 1.0, 1.0) for x, y, r in HOLES]
    # chamfer: everything above the plane through (CHAMFER_X, z=0) falling at CHAMFER_DEG towards +x
    s = np.tan(np.radians(CHAMFER_DEG))
    wedge = manifold3d.Manifold.hull_points(np.array(
        [[CHAMFER_X, sy * (Y / 2 + 1), 0.0] for sy in (-1, 1)] +
        [[X / 2 + 1, sy * (Y / 2 + 1), -(X / 2 + 1 - CHAMFER_X) * s] for sy in (-1, 1)] +
        [[xx, sy * (Y / 2 + 1), 1.0] for xx in (CHAMFER_X, X / 2 + 1) for sy in (-1, 1)]))
    cuts.append(wedge)
    part = manifold3d.Manifold.batch_boolean([part] + cuts, manifold3d.OpType.Subtract)
    adds = [_cyl(x, y, r, -0.5, h) for x, y, r, h in BOSSES]
    x0, x1, y0, y1, h = RIB
    adds.append(_box((x0, y0, -0.5), (x1, y1, h)))
    return manifold3d.Manifold.batch_boolean([part] + adds, manifold3d.OpType.Add)


@lru_cache(maxsize=1)
def _plate_arrays() -> tuple[np.ndarray, np.ndarray]:
    m = plate_manifold().to_mesh64()
    return np.asarray(m.vert_properties)[:, :3].copy(), np.asarray(m.tri_verts).astype(np.int64)


def plate_mesh() -> trimesh.Trimesh:
    """The plate as a watertight ``trimesh.Trimesh`` (object frame, mm; a fresh copy)."""
    V, F = _plate_arrays()
    return trimesh.Trimesh(V.copy(), F.copy(), process=False)


def chamfer_point(x: float, y: float) -> np.ndarray:
    """The point of the chamfer face above (x, y) (CHAMFER_X <= x <= PLATE[0] / 2)."""
    return np.array([x, y, -(x - CHAMFER_X) * np.tan(np.radians(CHAMFER_DEG))])
