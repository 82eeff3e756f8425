"""Computation budgets: no command runs unbounded.

Three kinds of work grow without a natural bound on a realistic cell: the number of convex
holes (occlusion shadows: surface points x convex pieces or triangles x device settings), a
mesh Boolean over those holes (volume, export), and rejection sampling of a space that the
holes almost fill. Each has a documented limit here. Work that would pass one raises
:class:`BudgetExceeded` naming the constraint, the count and the estimate *before* it is done;
volumes switch from the exact mesh Boolean to a seeded Monte Carlo estimate with its standard
error (:class:`VolumeEstimate`) instead of stopping.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Budget:
    """Limits of one computation (defaults are the documented budgets).

    Attributes:
        max_holes: most convex holes one C-space may get from the occlusion step (C6),
            counted after view-cone culling and before any shadow is built.
        exact_volume_max_holes: a space with at most this many holes gets its volume from the
            exact mesh Boolean (manifold3d); above, from :attr:`volume_samples` seeded samples.
        mesh_max_holes: most holes a mesh Boolean (export, STL/GLB) is attempted with.
        volume_samples: samples of the Monte Carlo volume estimate.
        volume_seed: seed of that estimate (deterministic: the same space, the same value).
        max_sample_candidates: most candidates drawn from the convex part by rejection
            sampling before :meth:`CSpace.sample` gives up.
    """

    max_holes: int = 200_000
    exact_volume_max_holes: int = 64
    mesh_max_holes: int = 400
    volume_samples: int = 200_000
    volume_seed: int = 0
    max_sample_candidates: int = 50_000_000

    def __post_init__(self):
        for name in ("max_holes", "exact_volume_max_holes", "mesh_max_holes", "volume_samples",
                     "max_sample_candidates"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ValueError(f"Budget.{name}: must be an integer >= 0, got {v!r}")
        if self.volume_samples < 1:
            raise ValueError(f"Budget.volume_samples: must be >= 1, got {self.volume_samples}")


#: The budget used when none is passed.
DEFAULT_BUDGET = Budget()


class BudgetExceeded(ValueError):
    """Work that would pass a :class:`Budget` limit: what, how much, the limit, and how the
    count was estimated."""

    def __init__(self, constraint: str, quantity: str, count: int, limit: int, estimate: str):
        self.constraint, self.quantity, self.count, self.limit, self.estimate = (constraint, quantity, int(count),
                                                                                 int(limit), estimate)
        super().__init__(f"{constraint}: would need {count} {quantity} (budget {limit}; {estimate}); "
                         f"stopped before computing it")


@dataclass(frozen=True)
class VolumeEstimate:
    """A C-space volume (mm^3) and how it was obtained.

    Attributes:
        value: the volume (mm^3).
        se: its standard error (mm^3); 0 for an exact value.
        method: ``"exact"`` (qhull for a convex space, a manifold3d Boolean otherwise) or
            ``"monte_carlo"`` (uniform samples of the convex part kept by exact membership).
        samples: number of Monte Carlo samples (0 for exact).
    """

    value: float
    se: float
    method: str
    samples: int = 0
