"""C3: feature geometry, exact for any orientation (paper Eq. CV3).

All surface points G_f must lie in the frustum at once. For a convex frustum this is the
intersection of C1 over the surface points -- exact for every orientation, 2D and 3D
features alike -- and is the default. The paper's scaling vectors (valid for the null
rotation and single-axis rotations) are in :mod:`.scaling` for comparison.
"""
from __future__ import annotations

import numpy as np

from ..cspace import CSpace
from ..feature import Feature
from ..sensor import Sensor
from ..types import ArrayLike
from .viewing import device_space


def c3_space(sensor: Sensor, feature: Feature, rotations: ArrayLike, *, device: str | None = None,
             frame: str | None = None) -> CSpace:
    """Exact C3: intersection of C1 over every surface point of ``feature``."""
    device = sensor.reference if device is None else device
    return device_space(sensor, device, feature.surface_points, np.reshape(rotations, (-1, 3, 3)),
                        frame=frame, label="C3")
