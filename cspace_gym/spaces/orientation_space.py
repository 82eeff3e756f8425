"""C2: a set or a continuous range of sensor orientations (paper Eq. CV2).

``c2_space`` intersects the C1 (or C3, C4, C5) spaces of a finite orientation set with one of
two engines, kept behind a small dictionary that tests loop over:
* ``"halfspace"`` (default): stack the halfspaces of every orientation, one qhull call;
* ``"manifold"``: the paper's way, Boolean intersection of the individual manifolds with
  manifold3d (kept as the reference engine).

``c2_certified`` goes beyond the paper, which warns that C2 does not hold between its sampled
orientations: it returns a space valid for *every* orientation of a continuous box of Euler
angles. Any orientation of the box is within angle theta (the sum of the per-axis half grid
spacings) of a grid node. For the node's device rotation R_d and an orientation of its cell,
the device rotation is R_d D with D a rotation by phi <= theta about some axis n; a point at
u = R_d^T (g - p) (relative to the positioning frame origin, node device axes) is seen at
D^T u, and for a frustum face a (row of ``A y <= b``, y = u - c)

    a . (D^T u - u) = sin(phi) a . (n x u) + (1 - cos phi) a . (n x (n x u))
                    <= sin(theta) |a x u| + (1 - cos theta) |a| |u|.

The right side is convex in u, so over the frustum it peaks at a vertex v (u = v + c):
lowering face i of every grid node by ``t_i = max_v sin(theta) |a_i x (v + c)| + (1 - cos
theta) |a_i| |v + c|`` certifies the whole box (or by ``2 sin(theta/2) |a_i| max_v |v + c|``,
the bound of the whole displacement, where that is smaller). The first version lowered every face by
``theta * max |v + c|`` (a point's whole displacement); the per-face bound only counts the
displacement across the face, e.g. the lateral distance for the near and far planes.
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
from ..types import ArrayLike, FloatArray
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
                             kinematic_error: ArrayLike | None = None, accuracy: bool = False) -> FloatArray:
    """Margin (mm) per face of ``device``'s viewing polytope (its rows, in order; with the
    depth limits when ``accuracy``) by which the face is lowered so that a space built on a
    grid whose cells deviate by at most ``theta`` radians holds for the whole range (module
    docstring)."""
    if not 0.0 <= theta <= np.pi / 2:
        raise ValueError(f"certification_tightening: theta must be in [0, pi/2] rad, got {theta}")
    geo = frame_geometry(sensor, device, frame)
    A = geo.device.viewing_polytope(with_accuracy=accuracy).A
    U = geo.device.frustum.vertices + geo.c        # vertices relative to the positioning frame origin
    cross = np.linalg.norm(np.cross(A[:, None, :], U[None, :, :]), axis=-1)                   # (f, v)
    radial = np.linalg.norm(A, axis=1)[:, None] * np.linalg.norm(U, axis=1)[None, :]
    # two sound bounds of the same supremum; keep the smaller per face. The per-face one (above)
    # is tighter for faces the vertices lie across; the whole displacement |D^T u - u| <=
    # 2 sin(theta/2) |u| is tighter (by O(theta^2)) where |a x u| ~ |a| |u|.
    tighten = np.minimum((np.sin(theta) * cross + (1.0 - np.cos(theta)) * radial).max(axis=1),
                         2.0 * np.sin(theta / 2) * radial.max(axis=1))
    if kinematic_error is not None:
        # the error box turns with the sensor: each of its corners moves by at most theta |e|,
        # so its support along a face normal a grows by at most theta |a| |e|
        tighten = tighten + theta * np.linalg.norm(A, axis=1) * float(np.linalg.norm(kinematic_error))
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
    tighten = certification_tightening(sensor, device, frame, theta, kinematic_error, accuracy)
    space = device_space(sensor, device, points, R, frame=frame, accuracy=accuracy,
                         kinematic_error=kinematic_error, tighten=tighten, label="C2 (certified)")
    space.meta.update({"range": orientations, "step": step, "theta_rad": theta, "tighten_mm": tighten.max(),
                       "tighten_per_face_mm": tighten,
                       "R_frame": np.asarray(R_frame, float)})
    return space
