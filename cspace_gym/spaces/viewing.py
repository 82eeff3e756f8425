"""The functional core: the set of positioning-frame positions from which an imaging device
sees a set of points, for a set of orientations, as halfspaces (paper Eq. C-C-1, CV2, CV3).

For a device d with frustum ``{y : A y <= b}`` (device frame), world rotation R_d and a
positioning frame P whose origin sits at ``-c`` in the device frame, a world point g is inside
the frustum exactly when ``A (R_d^T (g - p) - c) <= b``, i.e.

    (-A R_d^T) p <= b + A c - A R_d^T g                                           (*)

-- one halfspace per frustum face, surface point and orientation. This is the paper's
homeomorphism (point reflection of the frustum through g, Alg. "Homeomorphism
Characterization") written as halfspaces: stacking (*) over orientations gives C2
(Eq. CV2), over surface points the exact C3 (Eq. CV3), over devices C7, over features C9.
"""
from __future__ import annotations

import numpy as np

from ..cspace import CSpace
from ..polytope import Polytope
from ..sensor import PositioningFrame, Sensor
from ..types import ArrayLike, FloatArray


def frame_geometry(sensor: Sensor, device: str, frame: str | None = None) -> PositioningFrame:
    """Relative geometry of a device and a positioning frame (``"tcp"`` or a device name;
    default: the sensor's reference device): :meth:`Sensor.positioning_frame`."""
    return sensor.positioning_frame(device, frame)


def _rows(A: FloatArray, b: FloatArray, R_d: FloatArray, c: FloatArray, points: FloatArray
          ) -> tuple[FloatArray, FloatArray]:
    """Halfspaces (*) for rotations R_d (m,3,3) and points (k,3): shapes (m*k*f, 3), (m*k*f,)."""
    M = np.einsum("fj,mij->mfi", A, R_d)                   # A R_d^T, (m, f, 3)
    rhs = (b + A @ c)[None, None, :] - np.einsum("mfi,ki->mkf", M, points)
    Aw = np.broadcast_to(-M[:, None], (len(R_d), len(points)) + M.shape[1:])
    return Aw.reshape(-1, 3), rhs.reshape(-1)


def device_space(sensor: Sensor, device: str, points: ArrayLike, rotations: ArrayLike, *,
                 frame: str | None = None, accuracy: bool = False, kinematic_error: ArrayLike | None = None,
                 tighten: float | ArrayLike = 0.0, label: str = "C1") -> CSpace:
    """Positions of positioning frame ``frame`` from which ``device`` sees every point.

    Arguments:
        sensor: the sensor.
        device: name of the imaging device whose frustum is used.
        points: (k, 3) world points that must all lie in the frustum.
        rotations: (m, 3, 3) world rotations of the *reference device*; the space is valid
            for each of them (intersection, Eq. CV2).
        frame: positioning frame (``"tcp"`` or a device name; default the reference device).
        accuracy: also apply the device's depth limits (C5, exact).
        kinematic_error: per-axis half widths (mm) of a position error box along the
            reference device axes; the space is eroded by it (C4, exact).
        tighten: extra margin (mm) subtracted from every row, or one per face of the viewing
            polytope (used by the certified C2).
        label: name of the constraint set.
    """
    geo = frame_geometry(sensor, device, frame)
    R_ref = np.asarray(rotations, float).reshape(-1, 3, 3)
    pts = np.atleast_2d(np.asarray(points, float))
    poly = geo.device.viewing_polytope(with_accuracy=accuracy)
    R_ref_d = geo.R_ref_P @ geo.R_P_d
    R_d = R_ref @ R_ref_d
    A, b = _rows(poly.A, poly.b, R_d, geo.c, pts)
    if kinematic_error is not None:
        e = np.asarray(kinematic_error, float)
        # support of the box R_ref [-e, e] along each row: |a R_ref| e, per orientation block
        per = len(A) // len(R_ref)
        AR = np.einsum("mri,mij->mrj", A.reshape(len(R_ref), per, 3), R_ref)
        b = b - (np.abs(AR) @ e).reshape(-1)
    t = np.asarray(tighten, float)
    if t.ndim == 0:
        b = b - float(t)
    elif t.shape == (len(poly.b),):
        b = (b.reshape(-1, len(poly.b)) - t).reshape(-1)      # rows are ordered (orientation, point, face)
    else:
        raise ValueError(f"device_space: tighten must be a scalar or one value per face ({len(poly.b)}), "
                         f"got shape {t.shape}")
    conv = Polytope(A, b, normalize=False).with_interior_hint(
        ideal_position(sensor, device, pts.mean(axis=0), R_ref[0], frame))
    R_P = R_ref @ geo.R_ref_P
    return CSpace(conv, R_P, geo.frame, label, meta={"device": device, "points": len(pts)})


def ideal_position(sensor: Sensor, device: str, point: ArrayLike, rotation: ArrayLike,
                   frame: str | None = None) -> FloatArray:
    """Positioning-frame position that puts the centre of ``device``'s frustum on ``point``
    (reference device world rotation ``rotation``): the textbook viewpoint."""
    geo = frame_geometry(sensor, device, frame)
    R_d = np.asarray(rotation, float) @ geo.R_ref_P @ geo.R_P_d
    centre = geo.device.frustum.centre
    if geo.device.depth_limits is not None:
        lo, hi = geo.device.depth_limits
        z0 = max(geo.device.frustum.near, lo or 0.0)
        z1 = min(geo.device.frustum.far, hi if hi is not None else np.inf)
        if z0 < z1:
            centre = np.array([0.0, 0.0, (z0 + z1) / 2])
    # y = R_d^T (g - p) - c = centre  =>  p = g - R_d (centre + c)
    return np.asarray(point, float) - R_d @ (centre + geo.c)
