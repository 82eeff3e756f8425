"""Machined parts for inspection planning: a housing with pockets, bosses and ribs, built with
manifold3d, together with an exact convex cover for the occlusion space C6.

A :class:`HousingSpec` describes the part in its object frame (mm): a rectangular ``block``
whose *top* face is the object's z = 0 plane (as a scene's ``box`` shape), rectangular
``pockets`` milled down from the top, prismatic ``bosses`` (regular n-gon prisms, convex)
and rectangular ``ribs`` standing on the top face. :func:`housing_body` returns a
:class:`~cspace_gym.bodies.Body` whose mesh is the manifold3d Boolean
``block - pockets + bosses + ribs`` and whose convex pieces are built from the same
primitives, not by approximate convex decomposition:

* the block minus its pockets is cut by every pocket wall plane into an x-y grid of cells;
  a cell under a pocket keeps the height down to that pocket's floor, any other cell the full
  block height; cells of one grid column with the same height range are merged;
* every boss and every rib is one convex piece.

The pieces have disjoint interiors and their union is the solid, so they cover it exactly (the
sum of their volumes equals the mesh volume; checked at construction). That keeps the exact
shadow volumes of C6 tight and avoids coacd, whose run time on pocketed plates is unbounded in
practice.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import manifold3d
import numpy as np
import trimesh

from .bodies import Body, make_body
from .types import FloatArray

#: Relative tolerance of the cover check (sum of piece volumes against the mesh volume).
COVER_RTOL = 1e-6


@dataclass(frozen=True)
class Pocket:
    """A rectangular pocket ``[x0, x1] x [y0, y1]`` milled ``depth`` mm down from the top face."""

    x0: float
    x1: float
    y0: float
    y1: float
    depth: float


@dataclass(frozen=True)
class Boss:
    """A regular ``sides``-gon prism of circumradius ``radius`` centred at ``(x, y)`` standing
    ``height`` mm on the top face."""

    x: float
    y: float
    radius: float
    height: float
    sides: int = 8


@dataclass(frozen=True)
class Rib:
    """A rectangular rib ``[x0, x1] x [y0, y1]`` standing ``height`` mm on the top face."""

    x0: float
    x1: float
    y0: float
    y1: float
    height: float


@dataclass(frozen=True)
class HousingSpec:
    """``block``: (x, y, z) extents of the block, centred in x and y, top face at z = 0."""

    block: tuple[float, float, float]
    pockets: tuple[Pocket, ...] = field(default_factory=tuple)
    bosses: tuple[Boss, ...] = field(default_factory=tuple)
    ribs: tuple[Rib, ...] = field(default_factory=tuple)

    def __post_init__(self):
        bx, by, bz = _check_positive("housing block", self.block, 3)
        for i, p in enumerate(self.pockets):
            _check_rect(f"housing pockets[{i}]", p.x0, p.x1, p.y0, p.y1, bx, by)
            if not 0 < p.depth < bz:
                raise ValueError(f"housing pockets[{i}]: depth must be in (0, {bz}) (the block height), got {p.depth}")
        for i, b in enumerate(self.bosses):
            _check_positive(f"housing bosses[{i}] radius/height", (b.radius, b.height), 2)
            if int(b.sides) != b.sides or b.sides < 3:
                raise ValueError(f"housing bosses[{i}]: sides must be an integer >= 3, got {b.sides}")
            if abs(b.x) + b.radius > bx / 2 or abs(b.y) + b.radius > by / 2:
                raise ValueError(f"housing bosses[{i}]: the boss must stand on the block's top face")
        for i, r in enumerate(self.ribs):
            _check_rect(f"housing ribs[{i}]", r.x0, r.x1, r.y0, r.y1, bx, by)
            _check_positive(f"housing ribs[{i}] height", (r.height,), 1)
        for i, p in enumerate(self.pockets):
            for j, q in enumerate(self.pockets[:i]):
                if p.x0 < q.x1 and q.x0 < p.x1 and p.y0 < q.y1 and q.y0 < p.y1:
                    raise ValueError(f"housing pockets[{i}] overlaps pockets[{j}]")
            for kind, items in (("bosses", self.bosses), ("ribs", self.ribs)):
                for j, it in enumerate(items):
                    lo, hi = _footprint(it)
                    if lo[0] < p.x1 and p.x0 < hi[0] and lo[1] < p.y1 and p.y0 < hi[1]:
                        raise ValueError(f"housing {kind}[{j}] stands over pockets[{i}] (it must stand on the top face)")


def _check_positive(what, values, n) -> tuple[float, ...]:
    v = np.asarray(values, float).reshape(-1)
    if v.shape != (n,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"{what}: expected {n} positive finite numbers, got {list(values)}")
    return tuple(float(x) for x in v)


def _check_rect(what, x0, x1, y0, y1, bx, by) -> None:
    vals = np.array([x0, x1, y0, y1], float)
    if not np.all(np.isfinite(vals)) or not (x0 < x1 and y0 < y1):
        raise ValueError(f"{what}: expected x0 < x1 and y0 < y1, got {vals.tolist()}")
    if x0 < -bx / 2 or x1 > bx / 2 or y0 < -by / 2 or y1 > by / 2:
        raise ValueError(f"{what}: must lie within the block's top face "
                         f"[{-bx / 2}, {bx / 2}] x [{-by / 2}, {by / 2}], got {vals.tolist()}")


def _footprint(item) -> tuple[FloatArray, FloatArray]:
    if isinstance(item, Boss):
        return np.array([item.x - item.radius, item.y - item.radius]), np.array([item.x + item.radius, item.y + item.radius])
    return np.array([item.x0, item.y0]), np.array([item.x1, item.y1])


def _box_vertices(lo, hi) -> FloatArray:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    return lo + corners * (hi - lo)


def _boss_vertices(b: Boss) -> FloatArray:
    ang = 2 * np.pi * np.arange(int(b.sides)) / int(b.sides)
    ring = np.stack([b.x + b.radius * np.cos(ang), b.y + b.radius * np.sin(ang)], 1)
    return np.vstack([np.column_stack([ring, np.zeros(len(ring))]), np.column_stack([ring, np.full(len(ring), b.height)])])


def housing_pieces(spec: HousingSpec) -> list[FloatArray]:
    """Convex pieces (vertex arrays, object frame) with disjoint interiors whose union is the
    housing (see the module docstring)."""
    bx, by, bz = spec.block
    xs = sorted({-bx / 2, bx / 2, *[v for p in spec.pockets for v in (p.x0, p.x1)]})
    ys = sorted({-by / 2, by / 2, *[v for p in spec.pockets for v in (p.y0, p.y1)]})
    pieces = []
    for x0, x1 in zip(xs[:-1], xs[1:]):
        column = []
        for y0, y1 in zip(ys[:-1], ys[1:]):
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            top = 0.0
            for p in spec.pockets:
                if p.x0 < cx < p.x1 and p.y0 < cy < p.y1:
                    top = -p.depth
            if column and column[-1][3] == top and column[-1][1] == y0:
                column[-1][1] = y1
            else:
                column.append([y0, y1, x0, top])
        pieces += [_box_vertices([x0, y0, -bz], [x1, y1, top]) for y0, y1, x0, top in column]
    pieces += [_boss_vertices(b) for b in spec.bosses]
    pieces += [_box_vertices([r.x0, r.y0, 0.0], [r.x1, r.y1, r.height]) for r in spec.ribs]
    return pieces


def housing_mesh(spec: HousingSpec) -> trimesh.Trimesh:
    """The housing solid (object frame), ``block - pockets + bosses + ribs`` by manifold3d."""
    bx, by, bz = spec.block
    solid = manifold3d.Manifold.cube([bx, by, bz]).translate([-bx / 2, -by / 2, -bz])
    eps = 1.0     # pockets cut 1 mm above the top face so that no coplanar faces remain
    for p in spec.pockets:
        solid = solid - manifold3d.Manifold.cube([p.x1 - p.x0, p.y1 - p.y0, p.depth + eps]).translate(
            [p.x0, p.y0, -p.depth])
    for b in spec.bosses:
        solid = solid + manifold3d.Manifold.cylinder(b.height, b.radius, b.radius, int(b.sides)).translate([b.x, b.y, 0.0])
    for r in spec.ribs:
        solid = solid + manifold3d.Manifold.cube([r.x1 - r.x0, r.y1 - r.y0, r.height]).translate([r.x0, r.y0, 0.0])
    m = solid.to_mesh()
    mesh = trimesh.Trimesh(np.asarray(m.vert_properties, float)[:, :3], np.asarray(m.tri_verts, np.int64), process=True)
    return mesh


def housing_body(name: str, spec: HousingSpec) -> Body:
    """The housing as a :class:`~cspace_gym.bodies.Body` (object frame): manifold3d mesh and
    the exact convex cover :func:`housing_pieces`; raises ``ValueError`` if the cover's volume
    does not match the mesh (a spec whose primitives overlap in a way the cover misses)."""
    body = make_body(name, housing_mesh(spec), "hull")     # validates the mesh (watertight volume)
    mesh = body.mesh
    pieces = housing_pieces(spec)
    vol = float(sum(trimesh.convex.convex_hull(p).volume for p in pieces))
    if abs(vol - float(mesh.volume)) > COVER_RTOL * float(mesh.volume):
        raise ValueError(f"body {name}: convex pieces ({vol:.6g} mm^3) do not match the housing mesh "
                         f"({float(mesh.volume):.6g} mm^3)")
    info = {"decomposition": "housing", "mesh_volume": float(mesh.volume), "pieces_volume": vol,
            "pieces": len(pieces)}
    return replace(body, pieces=tuple(pieces), convex=False, info=info)


def housing_from_dict(d: dict) -> HousingSpec:
    """A spec from plain lists (the scene file's ``shape: {housing: ...}``): ``block: [x, y, z]``,
    ``pockets: [[x0, x1, y0, y1, depth], ...]``, ``bosses: [[x, y, radius, height(, sides)], ...]``,
    ``ribs: [[x0, x1, y0, y1, height], ...]``. Raises ``ValueError`` naming the entry."""
    def rows(key, n_min, n_max):
        out = []
        for i, r in enumerate(d.get(key) or []):
            if not isinstance(r, (list, tuple)) or not n_min <= len(r) <= n_max:
                raise ValueError(f"{key}[{i}]: expected a list of {n_min}" + (f"-{n_max}" if n_max > n_min else "")
                                 + f" numbers, got {r!r}")
            if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in r):
                raise ValueError(f"{key}[{i}]: expected numbers, got {r!r}")
            out.append([float(v) for v in r])
        return out

    unknown = set(d) - {"block", "pockets", "bosses", "ribs"}
    if unknown:
        raise ValueError(f"unknown keys {sorted(unknown)}; allowed ['block', 'bosses', 'pockets', 'ribs']")
    if "block" not in d:
        raise ValueError("block: missing required field")
    block = _check_positive("block", d["block"] if isinstance(d["block"], (list, tuple)) else [d["block"]], 3)
    return HousingSpec(block, tuple(Pocket(*r) for r in rows("pockets", 5, 5)),
                       tuple(Boss(*r[:4], int(r[4]) if len(r) > 4 else 8) for r in rows("bosses", 4, 5)),
                       tuple(Rib(*r) for r in rows("ribs", 5, 5)))


__all__ = ["Boss", "HousingSpec", "Pocket", "Rib", "housing_body", "housing_from_dict", "housing_mesh",
           "housing_pieces"]
