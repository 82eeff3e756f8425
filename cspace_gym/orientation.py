"""Sensor orientations: sets (paper Eq. CV2) and continuous ranges (certified C2).

Orientations are Z-Y-X Euler angles (alpha_z, beta_y, gamma_x) in degrees, relative to the null
orientation of a frame (a feature's or the object's): the reference device's world rotation is
``R_frame @ NULL_ORIENTATION @ euler_zyx(r)`` (see :mod:`cspace_gym.transforms`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .transforms import NULL_ORIENTATION, euler_zyx
from .types import ArrayLike, FloatArray
from .validation import finite_array


def world_rotations(R_frame: ArrayLike, eulers: ArrayLike) -> FloatArray:
    """(m, 3, 3) world rotations of the reference device for relative Euler angles (m, 3)."""
    e = finite_array("orientation euler_zyx", eulers)
    e = e.reshape(-1, 3)
    return np.asarray(R_frame, float) @ NULL_ORIENTATION @ euler_zyx(e)


def euler_grid(lo: ArrayLike, hi: ArrayLike, step: ArrayLike) -> FloatArray:
    """All combinations of angles from lo to hi (inclusive) per axis; ``step`` per axis (deg).
    A degenerate axis (lo == hi) contributes one value. The spacing is at most ``step``."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    step = np.broadcast_to(np.asarray(step, float), (3,))
    axes = []
    for a, b, s in zip(lo, hi, step):
        n = 1 if b == a else int(np.ceil((b - a) / s - 1e-9)) + 1
        axes.append(np.linspace(a, b, n) if n > 1 else np.array([a]))
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


@dataclass(frozen=True)
class OrientationRange:
    """A box of relative Euler angles: each of (alpha_z, beta_y, gamma_x) within [lo, hi] deg."""

    lo: FloatArray
    hi: FloatArray

    def __post_init__(self):
        lo = finite_array("orientation range lo", self.lo, (3,))
        hi = finite_array("orientation range hi", self.hi, (3,))
        if np.any(lo > hi):
            raise ValueError(f"orientation range: lo must not exceed hi, got lo={lo.tolist()}, hi={hi.tolist()}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @classmethod
    def from_dict(cls, d: dict) -> "OrientationRange":
        keys = ("alpha_z", "beta_y", "gamma_x")
        unknown = set(d) - set(keys)
        if unknown:
            raise ValueError(f"orientation range: unknown keys {sorted(unknown)}; allowed {list(keys)}")
        lo = [d.get(k, (0.0, 0.0))[0] for k in keys]
        hi = [d.get(k, (0.0, 0.0))[1] for k in keys]
        return cls(np.array(lo, float), np.array(hi, float))

    @property
    def centre(self) -> FloatArray:
        return (self.lo + self.hi) / 2

    def grid(self, step: float | ArrayLike) -> FloatArray:
        return euler_grid(self.lo, self.hi, step)

    def cell_deviation(self, step: float | ArrayLike) -> float:
        """Upper bound (radians) of the rotation angle between any orientation of the range
        and its nearest grid node: the sum of the per-axis half spacings (the rotation
        metric is bi-invariant, so a Z-Y-X composition deviates at most by the sum)."""
        g = [np.unique(self.grid(step)[:, i]) for i in range(3)]
        half = [0.0 if len(a) == 1 else float(np.max(np.diff(a))) / 2 for a in g]
        return float(np.radians(sum(half)))

    def sample(self, n: int, rng: np.random.Generator) -> FloatArray:
        return rng.uniform(self.lo, self.hi, size=(n, 3))
