"""C4 kinematic error and C5 sensor accuracy, exact (paper subsection "Constrained Spaces
using Scaling Vectors", Eq. V-Scaling / V-SUM, made exact):

* C4: the space eroded by the kinematic error box (Minkowski difference with the per-axis
  error box along the reference device axes): every position of the result stays valid
  after any displacement within the box. For a polytope in halfspace form this lowers each
  row by the box's support function.
* C5: the device's depth limits (z_min, z_max) as extra device-frame halfspaces.
The paper's scaling-vector versions are in :mod:`.scaling`.
"""
from __future__ import annotations

import numpy as np

from ..cspace import CSpace
from ..feature import Feature
from ..sensor import Sensor
from ..types import ArrayLike
from .viewing import device_space


def c4_space(sensor: Sensor, feature: Feature, rotations: ArrayLike, *, error: ArrayLike | None = None,
             device: str | None = None, frame: str | None = None) -> CSpace:
    """C3 eroded by the kinematic error box (default: the sensor's ``kinematic_error``)."""
    e = sensor.kinematic_error if error is None else np.asarray(error, float)
    if e is None:
        raise ValueError("c4_space: no kinematic error given and the sensor defines none")
    device = sensor.reference if device is None else device
    return device_space(sensor, device, feature.surface_points, np.reshape(rotations, (-1, 3, 3)),
                        frame=frame, kinematic_error=e, label="C4")


def c5_space(sensor: Sensor, feature: Feature, rotations: ArrayLike, *, device: str | None = None,
             frame: str | None = None) -> CSpace:
    """C3 with the device's depth limits (sensor accuracy) as extra halfspaces."""
    device = sensor.reference if device is None else device
    return device_space(sensor, device, feature.surface_points, np.reshape(rotations, (-1, 3, 3)),
                        frame=frame, accuracy=True, label="C5")
