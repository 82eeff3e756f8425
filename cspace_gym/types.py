"""Typed aliases used across cspace-gym, in one place (trimesh style).

Units everywhere in the library: millimetres and degrees.
"""
from __future__ import annotations

from typing import Sequence, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
#: A 3-vector in millimetres (position) or a unit direction.
Vec3 = Union[Sequence[float], FloatArray]
#: Z-Y-X Euler angles (alpha_z, beta_y, gamma_x) in degrees, as in the paper.
EulerZYX = Union[Sequence[float], FloatArray]
#: A 3x3 rotation matrix.
Rotation = FloatArray
#: A 4x4 homogeneous transform (millimetres).
Transform = FloatArray
#: An (n, 3) array of points in millimetres.
Points = FloatArray

__all__ = ["ArrayLike", "FloatArray", "BoolArray", "Vec3", "EulerZYX", "Rotation", "Transform", "Points"]
