"""How many convex holes the occlusion step (C6) would make, before making them.

The count is what the budget (:class:`cspace_gym.budget.Budget.max_holes`) is checked
against, so that a scene that would produce millions of shadows says so instead of running
out of memory. It is an *upper bound* computed from cheap vectorised tests only:

* a convex-piece body: surface points x pieces x distinct device-origin offsets;
* a triangle body (:mod:`cspace_gym.spaces.triangle_shadows`): per surface point (lifted by
  the surface tolerance along the feature normal, as for a carrying body), the triangles that
  face it and whose cone meets the ball around every offset's device-origin region, times
  the distinct offsets.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..bodies import Body
from ..cspace import CSpace
from ..feature import Feature
from ..orientation import RangeGrid
from ..sensor import Sensor
from .triangle_shadows import facing, meets_ball, unique_offsets
from .viewing import frame_geometry


@dataclass(frozen=True)
class HoleEstimate:
    """Upper bound of the holes of one occlusion step and how it was counted."""

    count: int
    points: int
    offsets: int
    per_body: dict

    @property
    def how(self) -> str:
        parts = ", ".join(f"{k}: {v}" for k, v in self.per_body.items())
        return (f"upper bound over {self.points} surface points x {self.offsets} distinct device offsets "
                f"(or swept offset sets), "
                f"per body {parts}")


def device_offsets(space: CSpace, sensor: Sensor, devices: Sequence[str] | None) -> np.ndarray:
    """(k, 3) distinct world offsets from the positioning frame to every device origin, over
    the space's rotations."""
    names = sensor.device_names if devices is None else list(devices)
    offs = [R_P @ frame_geometry(sensor, name, space.frame).t_P_d for name in names for R_P in space.rotations]
    return unique_offsets(offs)


def estimate_holes(space: CSpace, sensor: Sensor, features: Sequence[Feature], bodies: Sequence[Body], *,
                   devices: Sequence[str] | None = None, surface_tolerance: float = 0.5,
                   orientations: RangeGrid | None = None) -> HoleEstimate:
    """Upper bound of ``len(occlusion_holes(space, sensor, features, bodies, devices=devices,
    orientations=orientations))`` for the exact method (see the module doc). With a certified
    range a device whose origin moves with the orientation counts one swept hole per shadow
    (:func:`cspace_gym.spaces.occlusion.device_offset_sets`), not one per grid node."""
    if orientations is None:
        offs = device_offsets(space, sensor, devices)
        n_offs, eps = len(offs), 0.0
    else:
        from .occlusion import device_offset_sets

        sets = device_offset_sets(space, sensor, devices, orientations)
        offs = np.vstack([off for _, off, _ in sets])
        n_offs, eps = len(sets), max(e for *_, e in sets)
    V = space.convex.vertices
    lo, hi = V.min(axis=0), V.max(axis=0)
    c0, r = (lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2)
    mid = (offs.min(axis=0) + offs.max(axis=0)) / 2
    spread = float(np.max(np.linalg.norm(offs - mid, axis=1))) + eps
    pts = [(g + surface_tolerance * f.normal) for f in features for g in f.surface_points]
    per_body = {}
    for body in bodies:
        if body.info.get("decomposition") == "triangles":
            ts = body.triangle_set
            n = 0
            for g in pts:
                idx, _ = facing(g, ts)
                n += int(meets_ball(g, ts.subset(idx), c0 + mid, r + spread).sum())
            per_body[body.name] = n * n_offs
        else:
            per_body[body.name] = len(pts) * len(body.pieces) * n_offs
    return HoleEstimate(int(sum(per_body.values())), len(pts), n_offs, per_body)
