"""The robot domain model (paper section "Domain Models", subsection "Robot").

A :class:`RobotModel` says where the robot stands (``base``: the pose of its ``base_link``
frame in the world frame), how the sensor is mounted (``mount``: the reference device's lens
frame in the robot's ``tool0`` frame) and which workspace model C8 uses:

* ``("shell", r_min, r_max)``: the paper's half-sphere -- the reference device's origin within
  ``r_min..r_max`` mm of the base origin and not below the base plane;
* ``("kinematic",)``: the positions reachable by the FANUC M-20iA within its joint limits
  (see :mod:`cspace_gym.spaces.workspace`).

Kinematic constants of the FANUC M-20iA are those of the ROS-Industrial ``fanuc_m20ia_support``
package (``docs/fanuc_m20ia.md``): the ortho-parallel (OPW) geometry, the joint
offsets and sign corrections between OPW and URDF angles, and the URDF joint limits. Pure
numpy: this module imports neither pybullet nor ``envs``.

Frames: the base_link origin lies on the mounting surface, on the J1 axis; z up. ``tool0`` z is
the flange's +x axis (out of the faceplate); the wrist centre (J5 axis) is ``c4`` = 100 mm
behind the flange along tool0 z.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .transforms import checked_transform, invert
from .types import ArrayLike, FloatArray, Transform
from .validation import finite_scalar


@dataclass(frozen=True)
class KinematicConstants:
    """OPW parameters (mm) of an ortho-parallel arm with a spherical wrist, joint offsets and
    sign corrections (``q_urdf = (theta_opw + offset) * sign``) and URDF joint limits (deg)."""

    name: str
    a1: float
    a2: float
    b: float
    c1: float
    c2: float
    c3: float
    c4: float
    offsets_deg: tuple[float, ...]
    signs: tuple[float, ...]
    limits_deg: FloatArray = field(repr=False)

    @property
    def forearm(self) -> float:
        """Distance J3 -> wrist centre, ``sqrt(c3^2 + a2^2)`` (mm)."""
        return float(np.hypot(self.c3, self.a2))

    @property
    def forearm_angle_deg(self) -> float:
        """Angle of the J3 -> wrist centre vector above the forearm axis (deg), atan2(|a2|, c3)."""
        return float(np.degrees(np.arctan2(abs(self.a2), self.c3)))

    @property
    def shoulder(self) -> FloatArray:
        """J2 axis in the (radial, height) arm plane at J1 = 0 (mm)."""
        return np.array([self.a1, self.c1])

    @property
    def max_reach(self) -> float:
        """Largest horizontal distance of the wrist centre from the J1 axis (mm)."""
        return float(self.a1 + self.c2 + self.forearm)


#: FANUC M-20iA (ROS-Industrial fanuc_m20ia_support 0.5.1). Limits are the URDF radians
#: converted to degrees (J3 upper: 4.766843 rad = 273.12 deg).
FANUC_M20IA = KinematicConstants(
    name="fanuc_m20ia", a1=150.0, a2=-250.0, b=0.0, c1=525.0, c2=790.0, c3=835.0, c4=100.0,
    offsets_deg=(0.0, 0.0, -90.0, 0.0, 0.0, 180.0), signs=(1.0, 1.0, -1.0, -1.0, -1.0, -1.0),
    limits_deg=np.degrees(np.array([
        [-2.967060, 2.967060],   # J1 +-170
        [-1.745329, 2.792527],   # J2 -100 / +160
        [-3.228859, 4.766843],   # J3 -185 / +273.1
        [-3.490658, 3.490658],   # J4 +-200
        [-2.443461, 2.443461],   # J5 +-140
        [-4.712389, 4.712389],   # J6 +-270
    ])))

MODELS = {"fanuc_m20ia": FANUC_M20IA}


def _workspace(spec) -> tuple:
    if isinstance(spec, str):
        spec = (spec,)
    if not isinstance(spec, (tuple, list)) or not spec:
        raise ValueError(f"robot workspace: expected ('shell', r_min, r_max) or ('kinematic',), got {spec!r}")
    kind = spec[0]
    if kind == "kinematic":
        if len(spec) != 1:
            raise ValueError(f"robot workspace: 'kinematic' takes no parameters, got {list(spec[1:])}")
        return ("kinematic",)
    if kind == "shell":
        if len(spec) != 3:
            raise ValueError(f"robot workspace: 'shell' needs [r_min, r_max], got {list(spec[1:])}")
        lo = finite_scalar("robot workspace shell r_min", spec[1])
        hi = finite_scalar("robot workspace shell r_max", spec[2])
        if not 0.0 <= lo < hi:
            raise ValueError(f"robot workspace shell: need 0 <= r_min < r_max, got r_min={lo}, r_max={hi}")
        return ("shell", lo, hi)
    raise ValueError(f"robot workspace: unknown kind {kind!r}; use 'shell' or 'kinematic'")


@dataclass(frozen=True)
class RobotModel:
    """Arguments:
        model: kinematic model name (``"fanuc_m20ia"``).
        base: 4x4 pose of the robot's base_link frame in the world frame (mm).
        mount: 4x4 pose of the reference device's lens frame in the tool0 frame (mm).
        workspace: ``("shell", r_min, r_max)`` or ``("kinematic",)``.
    """

    model: str = "fanuc_m20ia"
    base: Transform = field(default_factory=lambda: np.eye(4))
    mount: Transform = field(default_factory=lambda: np.eye(4))
    workspace: tuple = ("shell", 1000.0, 1800.0)

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"robot model: unknown {self.model!r}; known models {sorted(MODELS)}")
        object.__setattr__(self, "base", checked_transform("robot base", self.base))
        object.__setattr__(self, "mount", checked_transform("robot mount", self.mount))
        object.__setattr__(self, "workspace", _workspace(self.workspace))

    @property
    def kinematics(self) -> KinematicConstants:
        return MODELS[self.model]

    @property
    def joint_limits_deg(self) -> FloatArray:
        return self.kinematics.limits_deg

    def tool0_pose(self, T_world_ref: ArrayLike) -> Transform:
        """World pose(s) of tool0 for world pose(s) (..., 4, 4) of the reference device:
        ``T_world_tool0 = T_world_ref @ mount^-1``."""
        return np.asarray(T_world_ref, float) @ invert(self.mount)

    def tool0_in_base(self, T_world_ref: ArrayLike) -> Transform:
        """tool0 pose(s) in the base_link frame (what an IK solver takes)."""
        return invert(self.base) @ self.tool0_pose(T_world_ref)

    def reference_pose(self, T_base_tool0: ArrayLike) -> Transform:
        """World pose(s) of the reference device for tool0 pose(s) in base_link (FK side)."""
        return self.base @ np.asarray(T_base_tool0, float) @ self.mount


def reference_offset(R_ref: ArrayLike, t_ref_frame: ArrayLike) -> FloatArray:
    """World vector from a positioning frame's origin to the reference device's origin when the
    positioning frame sits at ``t_ref_frame`` in the reference device frame (e.g. the TCP) and
    the reference device has world rotation ``R_ref``: ``-R_ref @ t_ref_frame``."""
    return -np.asarray(R_ref, float) @ np.asarray(t_ref_frame, float)


__all__ = ["FANUC_M20IA", "KinematicConstants", "MODELS", "RobotModel", "reference_offset"]
