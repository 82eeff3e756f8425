"""C1: frustum space, feature position and a fixed sensor orientation (paper Eq. C-C-1).

Three characterisations that give the same polytope for a convex frustum (tested):
* :func:`c1_space` -- halfspace form, the library's default (:mod:`.viewing`);
* :func:`c1_extreme_viewpoints` -- Alg. "Extreme Viewpoint Characterization": place the
  sensor so that each frustum vertex lies at the feature origin; the positioning frame's
  positions are the vertices of C1;
* :func:`c1_homeomorphism` -- Alg. "Homeomorphism Characterization": put the positioning
  frame at the feature origin and reflect the frustum's vertices through it.
For a non-convex 12-vertex frustum the two vertex methods return the hull of the 12
reflected vertices (an outer bound) while the halfspace form is the conservative convex
inner set (see :mod:`cspace_gym.frustum`).
"""
from __future__ import annotations

import numpy as np

from ..cspace import CSpace
from ..polytope import Polytope
from ..sensor import Sensor
from ..transforms import make_transform
from ..types import ArrayLike, FloatArray
from .viewing import device_space, frame_geometry


def c1_space(sensor: Sensor, point: ArrayLike, rotation: ArrayLike, *, device: str | None = None,
             frame: str | None = None) -> CSpace:
    """C1 for one surface point (the feature origin) and one orientation, as halfspaces."""
    device = sensor.reference if device is None else device
    return device_space(sensor, device, np.reshape(point, (1, 3)), np.reshape(rotation, (1, 3, 3)),
                        frame=frame, label="C1")


def _vertex_setup(sensor, device, frame, rotation):
    geo = frame_geometry(sensor, sensor.reference if device is None else device, frame)
    R_P = np.asarray(rotation, float) @ geo.R_ref_P
    T_P_d = make_transform(geo.R_P_d, geo.t_P_d)
    return geo, R_P, T_P_d


def c1_extreme_viewpoints(sensor: Sensor, point: ArrayLike, rotation: ArrayLike, *, device: str | None = None,
                          frame: str | None = None) -> tuple[FloatArray, CSpace]:
    """Paper Alg. 1: for each frustum vertex V_k, the positioning-frame pose that puts V_k on
    the feature origin. Returns (k, 4, 4) extreme viewpoint poses and the C1 they span."""
    geo, R_P, T_P_d = _vertex_setup(sensor, device, frame, rotation)
    g = np.asarray(point, float)
    V = geo.device.frustum.vertices
    poses = []
    for v in V:
        # T_world_P @ T_P_d @ v = g with T_world_P = [R_P | t]  =>  t = g - R_P (R_P_d v + t_P_d)
        t = g - R_P @ (T_P_d[:3, :3] @ v + T_P_d[:3, 3])
        poses.append(make_transform(R_P, t))
    poses = np.array(poses)
    space = CSpace(Polytope.from_points(poses[:, :3, 3]), R_P, geo.frame, "C1 (extreme viewpoints)")
    return poses, space


def c1_homeomorphism(sensor: Sensor, point: ArrayLike, rotation: ArrayLike, *, device: str | None = None,
                     frame: str | None = None) -> CSpace:
    """Paper Alg. 2: positioning frame at the feature origin, frustum vertices reflected
    through that pivot."""
    geo, R_P, T_P_d = _vertex_setup(sensor, device, frame, rotation)
    g = np.asarray(point, float)
    T_world_P = make_transform(R_P, g)
    T = T_world_P @ T_P_d
    W = geo.device.frustum.vertices @ T[:3, :3].T + T[:3, 3]
    reflected = 2.0 * g - W
    return CSpace(Polytope.from_points(reflected), R_P, geo.frame, "C1 (homeomorphism)")
