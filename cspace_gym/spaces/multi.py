"""C7 bistatic / multisensor (Alg. "Characterization of C-space ... second imaging device")
and C9 multi-feature (Alg. "Integration of C-space for multiple features").

Expressed in one positioning frame, every device's constraints are halfspaces on the same
position (the device's offset from the positioning frame is folded into each row, see
:mod:`.viewing`), so the paper's "translate C^{s2} by T^{s1}_{s2} and intersect" is a stack of
rows. The joint space of another device's frame is the same set rigidly translated
(paper's note), available through :meth:`cspace_gym.cspace.CSpace.translated` or by asking
for that ``frame`` directly.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from ..cspace import CSpace
from ..feature import Feature
from ..sensor import Sensor
from ..types import ArrayLike
from .viewing import device_space


def c9_space(sensor: Sensor, features: Sequence[Feature], rotations: ArrayLike, *, device: str | None = None,
             frame: str | None = None, accuracy: bool = False, kinematic_error: ArrayLike | None = None) -> CSpace:
    """Intersection of the feature-geometry spaces of all features (Alg. CV9)."""
    if not features:
        raise ValueError("c9_space: at least one feature is required")
    device = sensor.reference if device is None else device
    pts = np.vstack([f.surface_points for f in features])
    return device_space(sensor, device, pts, np.reshape(rotations, (-1, 3, 3)), frame=frame,
                        accuracy=accuracy, kinematic_error=kinematic_error, label="C9")


def c7_space(sensor: Sensor, features: Sequence[Feature], rotations: ArrayLike, *,
             devices: Sequence[str] | None = None, frame: str | None = None, accuracy: bool = True,
             kinematic_error: ArrayLike | None = None) -> CSpace:
    """Joint space of all ``devices`` (default: every device of the sensor) for all features,
    in positioning frame ``frame``: each device's C3 (+ C5 depth limits, + C4 erosion)
    intersected (Alg. CV7 step 5, for any number of devices)."""
    devices = sensor.device_names if devices is None else list(devices)
    parts = [c9_space(sensor, features, rotations, device=d, frame=frame, accuracy=accuracy,
                      kinematic_error=kinematic_error) for d in devices]
    joint = parts[0].intersect(*parts[1:]) if len(parts) > 1 else parts[0]
    return CSpace(joint.convex, joint.rotations, joint.frame, "C7", meta={"devices": devices})
