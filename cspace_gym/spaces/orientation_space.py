"""C2: a set or a continuous range of sensor orientations (paper Eq. CV2).

``c2_space`` intersects the C1 (or C3, C4, C5) spaces of a finite orientation set with one of
two engines, kept behind a small dictionary that tests loop over:
* ``"halfspace"`` (default): stack the halfspaces of every orientation, one qhull call;
* ``"manifold"``: the paper's way, Boolean intersection of the individual manifolds with
  manifold3d (kept as the reference engine).

``c2_certified`` goes beyond the paper, which warns that C2 does not hold between its sampled
orientations: it returns a space valid for *every* orientation of a continuous box of Euler
angles. Any orientation of the box is within angle theta (the sum of the per-axis half grid
spacings) of a grid node; a rotation by theta moves a point at distance r from the
positioning frame's origin by at most 2 r sin(theta/2) <= r theta. Tightening every halfspace
of every grid node by ``theta * r_max`` (r_max: the farthest frustum vertex from the
positioning frame origin) therefore certifies the whole box.
"""
from __future__ import annotations

from typing import Callable

import manifold3d
import numpy as np

from ..cspace import CSpace
from ..mesh import from_manifold, polytope_manifold
from ..orientation import OrientationRange, world_rotations
from ..polytope import Polytope
from ..sensor import Sensor
from ..types import ArrayLike
from .viewing import device_space, frame_geometry


def _halfspace_engine(spaces: list[CSpace]) -> CSpace:
    return spaces[0].intersect(*spaces[1:], label="C2")


def _manifold_engine(spaces: list[CSpace]) -> CSpace:
    solids = [polytope_manifold(s.convex, f"C1[{i}]") for i, s in enumerate(spaces)]
    if any(s.is_empty() for s in solids):
        conv = Polytope(np.array([[1.0, 0, 0], [-1.0, 0, 0]]), np.array([-1.0, -1.0]))
    else:
        V, _ = from_manifold(manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Intersect))
        if len(V) < 4:
            conv = Polytope(np.array([[1.0, 0, 0], [-1.0, 0, 0]]), np.array([-1.0, -1.0]))
        else:
            conv = Polytope.from_points(V)
    R = np.concatenate([s.rotations for s in spaces])
    return CSpace(conv, R, spaces[0].frame, "C2", meta={"engine": "manifold"})


#: Engines for intersecting the spaces of an orientation set.
C2_ENGINES: dict[str, Callable[[list[CSpace]], CSpace]] = {
    "halfspace": _halfspace_engine,
    "manifold": _manifold_engine,
}


def c2_space(sensor: Sensor, points: ArrayLike, rotations: ArrayLike, *, device: str | None = None,
             frame: str | None = None, engine: str = "halfspace", accuracy: bool = False,
             kinematic_error: ArrayLike | None = None) -> CSpace:
    """Intersection over an orientation set of the per-orientation spaces for ``points``
    (one point: C1 per orientation, the paper's C2; all surface points: C3 per orientation)."""
    if engine not in C2_ENGINES:
        raise ValueError(f"c2_space: unknown engine {engine!r}; choose from {sorted(C2_ENGINES)}")
    device = sensor.reference if device is None else device
    R = np.asarray(rotations, float).reshape(-1, 3, 3)
    if engine == "halfspace":
        return device_space(sensor, device, points, R, frame=frame, accuracy=accuracy,
                            kinematic_error=kinematic_error, label="C2")
    spaces = [device_space(sensor, device, points, R[i:i + 1], frame=frame, accuracy=accuracy,
                           kinematic_error=kinematic_error, label=f"C1[{i}]") for i in range(len(R))]
    return C2_ENGINES[engine](spaces)


def certification_tightening(sensor: Sensor, device: str, frame: str | None, theta: float,
                             kinematic_error: ArrayLike | None = None) -> float:
    """Margin (mm) by which every halfspace of ``device`` is lowered so that a space built on
    a grid whose cells deviate by at most ``theta`` radians holds for the whole range."""
    geo = frame_geometry(sensor, device, frame)
    # farthest frustum vertex from the positioning frame origin (at -c in the device frame)
    r_max = float(np.linalg.norm(geo.device.frustum.vertices + geo.c, axis=1).max())
    tighten = theta * r_max
    if kinematic_error is not None:
        # the error box turns with the sensor: its support grows by at most theta * |e|
        tighten += theta * float(np.linalg.norm(kinematic_error))
    return tighten


def c2_certified(sensor: Sensor, points: ArrayLike, R_frame: ArrayLike, orientations: OrientationRange,
                 step: float = 2.5, *, device: str | None = None, frame: str | None = None,
                 accuracy: bool = False, kinematic_error: ArrayLike | None = None) -> CSpace:
    """A space valid for every orientation in a continuous Euler box (relative to the null
    orientation of ``R_frame``), certified by grid + tightening (see module docstring)."""
    device = sensor.reference if device is None else device
    eulers = orientations.grid(step)
    R = world_rotations(R_frame, eulers)
    theta = orientations.cell_deviation(step)
    tighten = certification_tightening(sensor, device, frame, theta, kinematic_error)
    space = device_space(sensor, device, points, R, frame=frame, accuracy=accuracy,
                         kinematic_error=kinematic_error, tighten=tighten, label="C2 (certified)")
    space.meta.update({"range": orientations, "step": step, "theta_rad": theta, "tighten_mm": tighten,
                       "R_frame": np.asarray(R_frame, float)})
    return space
