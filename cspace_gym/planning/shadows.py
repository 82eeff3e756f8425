"""Occlusion holes (C6, exact shadow volumes) shared by every orientation of the planning set O.

:func:`cspace_gym.spaces.occlusion.occlusion_holes` truncates each shadow
``{g + t (q - g) : q in K, t >= 1}`` of a surface point g and a convex piece K at the bounding
ball of one space, so its hulls are rebuilt for every orientation. For planning the truncation
is taken from the sensor instead: a device that sees g has g inside its frustum, so its origin
lies within ``d_max`` (the largest distance from a frustum's apex to its vertices, over the
devices) of g, and with ``v`` the largest halfspace violation of g for K (a lower bound of
|q - g|), ``t <= (d_max + tolerance) / v`` covers every such origin. The truncated shadow is the
same convex set for every orientation and device; a device's hole in positioning-frame
coordinates is that shadow translated by minus the device's offset at the orientation, kept
when it can meet the space's bounding ball. This is exact (the same occluded positions as
``occlusion_holes`` inside the frusta) and builds each hull once per plan.

Surface points follow the same carrying rule as ``occlusion_holes``
(:func:`cspace_gym.spaces.occlusion.sight_points`). A lifted point inside a piece or buried in
the body falls back to ``occlusion_holes`` (signalled by ``None``).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..cspace import CSpace
from ..feature import Feature
from ..polytope import Polytope
from ..sensor import Sensor
from ..spaces.occlusion import shadow_polytope, sight_points
from ..types import FloatArray

#: Lift (mm) of a carried surface point, as in :func:`cspace_gym.spaces.occlusion.occlusion_holes`.
SURFACE_TOLERANCE = 0.5


class ShadowCache:
    """Per (feature, body) the truncated shadows of every surface point and piece."""

    def __init__(self, sensor: Sensor, surface_tolerance: float = SURFACE_TOLERANCE):
        self.tol = float(surface_tolerance)
        self.reach = max(float(np.max(np.linalg.norm(sensor.device(d).frustum.vertices, axis=1)))
                         for d in sensor.device_names) + self.tol
        self._cache: dict = {}

    def shadows(self, f: Feature, body) -> list[Polytope] | None:
        key = (f.name, id(body))
        if key not in self._cache:
            self._cache[key] = self._build(f, body)
        return self._cache[key]

    def _build(self, f: Feature, body) -> list[Polytope] | None:
        out = []
        for sp in sight_points(f, [body], self.tol)[body.name]:
            if sp.buried:
                return None
            for P, Q in zip(body.piece_polytopes, body.pieces):
                v = -float(P.slack(sp.start)[0])
                if v <= 1e-9:
                    return None
                S = shadow_polytope(sp.start, Q, (self.reach / v) * (1 + 1e-6) + 1e-6)
                if S is not None:
                    out.append(S)
        return out

    def holes(self, f: Feature, bodies: Sequence, space: CSpace, offsets: Sequence[FloatArray]) -> list[Polytope] | None:
        """The occlusion holes of ``f`` for ``space`` (one rotation), every device offset
        (positioning frame -> device origin, world); None: use ``occlusion_holes``."""
        V = space.convex.vertices
        c0 = (V.min(axis=0) + V.max(axis=0)) / 2
        r = float(np.max(np.linalg.norm(V - c0, axis=1)))
        holes = []
        for body in bodies:
            shadows = self.shadows(f, body)
            if shadows is None:
                return None
            for S in shadows:
                for off in offsets:
                    if S.slack(c0 + off)[0] >= -r:
                        holes.append(S.translate(-off))
        return holes
