"""Boundary validation: one clear ``ValueError`` naming the field and the reason.

Domain models call these helpers in their constructors so that nothing deeper in the
library has to re-check its input.
"""
from __future__ import annotations

import numpy as np

from .types import ArrayLike, FloatArray


def finite_array(field: str, value: ArrayLike, shape: tuple[int | None, ...] | None = None) -> FloatArray:
    """Return ``value`` as a float array, raising if it is not finite or of the wrong shape."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{field}: expected numbers, got {value!r}") from exc
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, arr.shape))
        if not ok:
            want = "x".join("n" if s is None else str(s) for s in shape)
            raise ValueError(f"{field}: expected shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: must be finite (no NaN or inf), got {value!r}")
    return arr


def finite_scalar(field: str, value: float) -> float:
    arr = finite_array(field, value)
    if arr.ndim != 0:
        raise ValueError(f"{field}: expected a number, got {value!r}")
    return float(arr)


def positive(field: str, value: float) -> float:
    v = finite_scalar(field, value)
    if v <= 0:
        raise ValueError(f"{field}: must be positive, got {v}")
    return v


def non_negative(field: str, value: float) -> float:
    v = finite_scalar(field, value)
    if v < 0:
        raise ValueError(f"{field}: must be non-negative, got {v}")
    return v


def angle_open(field: str, value: float, upper: float = 180.0) -> float:
    """An angle strictly inside (0, upper) degrees (e.g. a field of view)."""
    v = finite_scalar(field, value)
    if not 0.0 < v < upper:
        raise ValueError(f"{field}: must lie strictly between 0 and {upper} degrees, got {v}")
    return v


def rotation_matrix(field: str, value: ArrayLike, tol: float = 1e-6) -> FloatArray:
    """A proper rotation: orthonormal with determinant +1."""
    R = finite_array(field, value, (3, 3))
    err = np.abs(R @ R.T - np.eye(3)).max()
    if err > tol:
        raise ValueError(f"{field}: rotation matrix is not orthonormal (|R R^T - I| = {err:.3g})")
    if np.linalg.det(R) < 0:
        raise ValueError(f"{field}: rotation matrix has determinant -1 (a reflection)")
    return R


def unit_vector(field: str, value: ArrayLike) -> FloatArray:
    v = finite_array(field, value, (3,))
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise ValueError(f"{field}: zero vector has no direction")
    return v / n
