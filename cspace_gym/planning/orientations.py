"""The orientation set O of viewpoint planning.

In planning, O is a set of *choices*: each viewpoint takes one orientation of O (in ``sample``
and ``integrate``, by contrast, an orientation set is a requirement that every member holds).

* The scene gives a ``set`` (relative to the object or a feature): O is that set.
* The scene gives a ``range``: O is the range's grid at its step (each node one choice).
* The scene gives one orientation: the planner builds O itself, :func:`incidence_cone_grid`.
"""
from __future__ import annotations

import numpy as np

from ..orientation import world_rotations
from ..types import FloatArray

#: Features whose normals differ by less than this (deg) share a face of the grid.
FACE_TOLERANCE_DEG = 1.0
#: Share of the maximal incidence used as the grid's cone half angle (the rest is left to the
#: spread of the surface points and to the bistatic partner device).
CONE_SHARE = 0.6
#: Cone half angle (deg) when the sensor has no maximal incidence.
DEFAULT_CONE_DEG = 25.0
#: Golden angle (rad) of the spiral grid.
GOLDEN = np.pi * (3.0 - np.sqrt(5.0))


def cone_eulers(n: int, half_angle_deg: float) -> FloatArray:
    """(n, 3) relative Z-Y-X angles (alpha_z = 0, beta_y, gamma_x) whose optical axes cover the
    cone of ``half_angle_deg`` around the null orientation: the null orientation first, then
    ``n - 1`` directions on a golden-angle (Vogel) spiral, equal area per direction in the cap."""
    if int(n) != n or n < 1:
        raise ValueError(f"orientations: expected a positive integer per face, got {n!r}")
    if not 0 <= half_angle_deg < 90:
        raise ValueError(f"orientations: cone half angle must be in [0, 90) deg, got {half_angle_deg}")
    out = [np.zeros(3)]
    cap = 1.0 - np.cos(np.radians(half_angle_deg))
    for k in range(1, int(n)):
        tilt = np.arccos(1.0 - cap * k / (n - 1))          # equal-area rings, the last on the cone
        az = k * GOLDEN
        d = np.array([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
        gamma = np.degrees(np.arcsin(np.clip(-d[1], -1, 1)))   # Ry(beta) Rx(gamma) e_z = d
        beta = np.degrees(np.arctan2(d[0], d[2]))
        out.append(np.array([0.0, beta, gamma]))
    return np.array(out)


def faces(features) -> list[list[int]]:
    """Indices of features grouped by normal (within FACE_TOLERANCE_DEG), first-seen order."""
    groups: list[list[int]] = []
    cos_tol = np.cos(np.radians(FACE_TOLERANCE_DEG))
    for i, f in enumerate(features):
        for g in groups:
            if float(features[g[0]].normal @ f.normal) >= cos_tol:
                g.append(i)
                break
        else:
            groups.append([i])
    return groups


def incidence_cone_grid(features, n_per_face: int, max_incidence_deg: float | None) -> FloatArray:
    """(m, 3, 3) world rotations of the reference device: for every face (features sharing a
    normal, :func:`faces`) the ``n_per_face`` orientations of :func:`cone_eulers` relative to
    the face's first feature, cone half angle ``CONE_SHARE * max_incidence`` (or
    DEFAULT_CONE_DEG). ``m = n_per_face * number of faces``."""
    half = DEFAULT_CONE_DEG if max_incidence_deg is None else CONE_SHARE * float(max_incidence_deg)
    eulers = cone_eulers(n_per_face, half)
    return np.concatenate([world_rotations(features[g[0]].rotation, eulers) for g in faces(features)])


def orientation_set(scene, features, n_per_face: int | None = None) -> tuple[FloatArray, str]:
    """O for a scene and its planned features: (m, 3, 3) world rotations and how it was made
    (``"set"``, ``"range grid"`` or ``"incidence-cone grid, N per face"``). ``n_per_face``
    (``--orientations``) applies to a single-orientation scene only."""
    spec = scene.orientation
    if spec.kind in ("set", "range"):
        if n_per_face is not None:
            raise ValueError(f"orientations: scene {scene.name} gives an orientation {spec.kind}; "
                             "--orientations applies only to a scene with one orientation")
        return scene.rotations(), "set" if spec.kind == "set" else f"range grid (step {spec.step} deg)"
    n = 7 if n_per_face is None else n_per_face
    R = incidence_cone_grid(list(features), n, scene.sensor.max_incidence)
    return R, f"incidence-cone grid, {n} per face"
