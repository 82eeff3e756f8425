"""C2: a set or a continuous range of sensor orientations (paper Eq. CV2).

``c2_space`` intersects the C1 (or C3, C4, C5) spaces of a finite orientation set with one of
two engines, kept behind a small dictionary that tests loop over:
* ``"halfspace"`` (default): stack the halfspaces of every orientation, one qhull call;
* ``"manifold"``: the paper's way, Boolean intersection of the individual manifolds with
  manifold3d (kept as the reference engine).

``c2_certified`` goes beyond the paper, which warns that C2 does not hold between its sampled
orientations: it returns a space valid for *every* orientation of a continuous box of Euler
angles. It keeps every row of the grid's C2 and lowers face i of the viewing polytope (rows
``a_i . y <= b_i``) by a margin t_i, the smaller of two sound bounds:

Interpolation bound (second order, :func:`interpolation_tightening`). With x = g - p the point
relative to the positioning frame, the face condition at orientation e is linear in the rotated
face normal: ``(R_d(e) a_i) . x <= b_i + a_i . c`` (the kinematic-error box turns with the
sensor, so its support along the row does not depend on e). By the interpolation bound of
:mod:`cspace_gym.orientation`, ``(R_d(e) a_i) . x <= max_k (R_d(e_k) a_i) . x + kappa |a_i| |x|``
over the corners e_k of e's grid cell, kappa = sum_j h_j^2 / 8 for the spacings h_j (rad). At a
corner the point lies in the frustum, so ``|x| = |y + c| <= r = max_v |v + c|`` over the viewing
polytope's vertices v, and ``t_i = kappa |a_i| r`` certifies the box: at a 2.5 deg step about
0.5 mm (lens frame), so the certified space keeps nearly all of the robust set (the positions
valid for every orientation of the box; the grid's C2 is an upper bound of it).

Nearest-node bound (first order, :func:`rotation_tightening`, the previous version). Any
orientation of the box is within angle theta (the sum of the per-axis half spacings) of a grid
node; the device rotation is R_d D with D a rotation by phi <= theta about some axis n, a point
at u = R_d^T (g - p) is seen at D^T u, and for a face a

    a . (D^T u - u) = sin(phi) a . (n x u) + (1 - cos phi) a . (n x (n x u))
                    <= sin(theta) |a x u| + (1 - cos theta) |a| |u|,

convex in u, so over the frustum it peaks at a vertex: ``t_i = max_v sin(theta) |a_i x (v + c)|
+ (1 - cos theta) |a_i| |v + c|`` (or ``2 sin(theta/2) |a_i| max_v |v + c|`` where smaller). It
is only smaller than the interpolation bound for very coarse grids.

Each bound holds for every orientation of the range row by row, so their minimum per face does.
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
from .viewing import device_space, frame_geometry, ideal_position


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


def _radius(geo, accuracy: bool) -> float:
    """max |v + c| over the viewing polytope's vertices v (and the frustum's, a superset)."""
    U = np.vstack([geo.device.frustum.vertices, geo.device.viewing_polytope(with_accuracy=accuracy).vertices])
    return float(np.linalg.norm(U + geo.c, axis=1).max())


def rotation_tightening(sensor: Sensor, device: str, frame: str | None, theta: float,
                        kinematic_error: ArrayLike | None = None, accuracy: bool = False) -> FloatArray:
    """Nearest-node margin (mm) per face of ``device``'s viewing polytope (its rows, in order;
    with the depth limits when ``accuracy``) for a grid whose cells deviate by at most ``theta``
    radians from a node (module docstring)."""
    if not 0.0 <= theta <= np.pi / 2:
        raise ValueError(f"rotation_tightening: theta must be in [0, pi/2] rad, got {theta}")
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
        # in the node's device frame the error box's offset R_ref_d^T delta turns by D as well:
        # each of its corners moves by at most theta |e| along a face normal of norm |a|
        tighten = tighten + theta * np.linalg.norm(A, axis=1) * float(np.linalg.norm(kinematic_error))
    return tighten


def interpolation_tightening(sensor: Sensor, device: str, frame: str | None, kappa: float,
                             accuracy: bool = False) -> FloatArray:
    """Interpolation margin (mm) per face of ``device``'s viewing polytope, ``kappa |a_i| r``
    (module docstring; ``kappa`` from :meth:`OrientationRange.interpolation_bound`). It holds
    with or without a kinematic-error box."""
    if not (np.isfinite(kappa) and kappa >= 0.0):
        raise ValueError(f"interpolation_tightening: kappa must be finite and >= 0, got {kappa}")
    geo = frame_geometry(sensor, device, frame)
    A = geo.device.viewing_polytope(with_accuracy=accuracy).A
    return kappa * np.linalg.norm(A, axis=1) * _radius(geo, accuracy)


def certification_tightening(sensor: Sensor, device: str, frame: str | None, orientations: OrientationRange,
                             step: float | ArrayLike, kinematic_error: ArrayLike | None = None,
                             accuracy: bool = False) -> FloatArray:
    """Margin (mm) per face of ``device``'s viewing polytope that makes the C2 of the grid of
    ``orientations`` at ``step`` hold for the whole range: the smaller of the interpolation and
    the nearest-node bounds, per face (module docstring)."""
    theta = orientations.cell_deviation(step)
    first = (rotation_tightening(sensor, device, frame, theta, kinematic_error, accuracy)
             if theta <= np.pi / 2 else np.inf)
    return np.minimum(first, interpolation_tightening(sensor, device, frame,
                                                      orientations.interpolation_bound(step), accuracy))


def c2_certified(sensor: Sensor, points: ArrayLike, R_frame: ArrayLike, orientations: OrientationRange,
                 step: float = 2.5, *, device: str | None = None, frame: str | None = None,
                 accuracy: bool = False, kinematic_error: ArrayLike | None = None) -> CSpace:
    """A space valid for every orientation in a continuous Euler box (relative to the null
    orientation of ``R_frame``), certified by grid + tightening (see module docstring)."""
    device = sensor.reference if device is None else device
    eulers = orientations.grid(step)
    R = world_rotations(R_frame, eulers)
    theta = orientations.cell_deviation(step)
    tighten = certification_tightening(sensor, device, frame, orientations, step, kinematic_error, accuracy)
    space = device_space(sensor, device, points, R, frame=frame, accuracy=accuracy,
                         kinematic_error=kinematic_error, tighten=tighten, label="C2 (certified)")
    # the textbook viewpoint of the range's centre orientation is a better interior hint than
    # that of the first node (a corner of the box); qhull falls back to an LP when it is not inside
    centre = world_rotations(R_frame, orientations.centre[None])[0]
    space.convex.with_interior_hint(ideal_position(sensor, device, np.atleast_2d(points).mean(axis=0), centre, frame))
    space.meta.update({"range": orientations, "step": step, "theta_rad": theta,
                       "kappa": orientations.interpolation_bound(step), "tighten_mm": tighten.max(),
                       "tighten_per_face_mm": tighten,
                       "R_frame": np.asarray(R_frame, float)})
    return space


def c2_sampled(sensor: Sensor, points: ArrayLike, R_frame: ArrayLike, orientations: OrientationRange, n: int,
               rng: np.random.Generator, *, device: str | None = None, frame: str | None = None,
               boundary: float = 0.5) -> CSpace:
    """Monte-Carlo estimate of the robust set of a range: the C2 of ``n`` random orientations
    of ``orientations`` (relative to the null orientation of ``R_frame``), the positions valid
    for each of them. It contains the robust set (the positions valid for every orientation of
    the range), so ``c2_certified(...).volume / c2_sampled(...).volume`` under-estimates the
    share of the robust set that certification keeps.

    Each angle is at its lower or its upper limit with probability ``boundary / 2`` each and
    uniform in between otherwise: the binding orientations lie on the faces, edges and corners
    of the box, which uniform draws in 3D rarely approach (measured: uniform draws
    over-estimate the robust set by about 12 % for +-10 deg per axis)."""
    if int(n) < 1:
        raise ValueError(f"c2_sampled: n must be a positive number of orientations, got {n}")
    if not 0.0 <= boundary <= 1.0:
        raise ValueError(f"c2_sampled: boundary must be a probability in [0, 1], got {boundary}")
    device = sensor.reference if device is None else device
    u = orientations.sample(int(n), rng)
    pick = rng.uniform(size=u.shape)
    e = np.where(pick < boundary / 2, orientations.lo, np.where(pick < boundary, orientations.hi, u))
    space = device_space(sensor, device, points, world_rotations(R_frame, e), frame=frame, label="C2 (sampled)")
    centre = world_rotations(R_frame, orientations.centre[None])[0]
    space.convex.with_interior_hint(ideal_position(sensor, device, np.atleast_2d(points).mean(axis=0), centre, frame))
    return space
