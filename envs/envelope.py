"""The lower envelope of the facet depths along a segment (the exact occlusion margin of
:mod:`envs.batch_check`): its maximum over t in [0, 1] (:func:`envelope_max`) and its start at
t = 0 (:func:`envelope_start`), which decides most segments without walking it.

Along ``x(t) = g + t (o - g)`` the depth inside facet f of a convex piece is the line
``num_f - t den_f`` (``num = b - A g``, ``den = A (o - g)``); the segment meets the piece's
interior iff ``max_t min_f (num_f - t den_f) > 0``
(:class:`cspace_gym.spaces.occlusion_check.OcclusionTest`, whose all-pairs form these equal).
"""
from __future__ import annotations

import numpy as np


def envelope_max(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """``max_{t in [0, 1]} min_f (num_f - t den_f)`` over the FIRST axis of (F, k) arrays, exactly.

    The lower envelope of the facet depths along a segment is concave and piecewise linear, so
    its maximum is found by walking it from t = 0 (a simplex pivot per kink): the active line
    ``a`` (smallest depth, and among ties the one falling fastest) is followed while it rises
    (``den_a < 0``) until the first line falling faster crosses it; the walk stops where the new
    active line falls or at t = 1. Each pivot is O(F) and strictly increases ``den_a``, so at
    most F pivots (almost always none: a segment from a surface point stops at t = 0). Same
    value as the O(F^2) all-pairs form of :class:`cspace_gym.spaces.occlusion_check.OcclusionTest`
    (tested). Facets first: numpy reduces across rows much faster than along short rows."""
    num = np.ascontiguousarray(num, float)
    den = np.ascontiguousarray(den, float)
    m0 = num.min(axis=0)
    d_act = np.where(num <= m0, den, -np.inf).max(axis=0)   # fastest-falling active line at t = 0
    out = m0.copy()                                   # d_act >= 0: the envelope falls from t = 0
    idx = np.flatnonzero(d_act < 0)
    if not len(idx):
        return out
    n_, d_ = num[:, idx].T, den[:, idx].T             # the few rising ones, (k', F)
    r = np.arange(len(idx))
    a = np.argmax(np.where(n_ <= m0[idx, None], d_, -np.inf), axis=1)
    t = np.zeros(len(idx))
    while len(idx):
        na, da = n_[r, a], d_[r, a]
        steeper = d_ > da[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            tf = np.where(steeper, (n_ - na[:, None]) / (d_ - da[:, None]), np.inf)
        tf = np.maximum(tf, t[:, None])               # rounding never walks back
        t_next = tf.min(axis=1)
        end = t_next >= 1.0                           # no kink before t = 1: the end point
        out[idx[end]] = (na - da)[end]
        b = np.argmax(np.where(tf <= t_next[:, None], d_, -np.inf), axis=1)
        top = ~end & (d_[r, b] >= 0)                  # the new active line falls: the maximum
        out[idx[top]] = (na - t_next * da)[top]
        go = ~end & ~top
        idx, a, t, n_, d_ = idx[go], b[go], t_next[go], n_[go], d_[go]
        r = np.arange(len(idx))
    return out


def envelope_start(A: np.ndarray, num: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The envelope at t = 0 of each pair: its value ``m0 = min_f num_f`` (pose-independent)
    and the facets active there (``num_f == m0``; distinct ones, padding repeats dropped, ties
    repeated to the largest count). When none of them rises along the segment (``A_f . d >= 0``
    for the fastest-falling), the envelope's maximum is m0 (:func:`envelope_max`'s first test).
    A (q, F, 3), num (q, F) -> (q,), (q, T, 3)."""
    if not len(num):
        return np.zeros(0), np.zeros((0, 1, 3))
    m0 = num.min(axis=1)
    act = num <= m0[:, None]
    act[:, 1:] &= ~(np.all(A[:, 1:] == A[:, :-1], axis=2) & (num[:, 1:] == num[:, :-1]))   # padding repeats
    order = np.argsort(~act, axis=1, kind="stable")                   # active facets first
    n_act = act.sum(axis=1)
    cols = order[np.arange(len(num))[:, None], np.minimum(np.arange(int(n_act.max()))[None], n_act[:, None] - 1)]
    return m0, np.take_along_axis(A, cols[..., None], axis=1)
