"""Benchmark of the C-space core (issue: analytic C-space library).

Times, in one run: C1, exact C3, and C2 with 27, 75 and 363 orientations for both engines
(halfspace and manifold3d), plus the manifold3d/halfspace ratio. Every figure is also given
as a ratio against a reference workload measured in the same run (this machine is noisy).

    python bench/bench_cspace.py [--repeat 30]
"""
from __future__ import annotations

import argparse

import numpy as np

from cspace_gym import Feature, OrientationRange, comet_pro_ae, euler_grid, world_rotations
from cspace_gym.spaces import c1_space, c2_certified, c2_space, c3_space
from cspace_gym.spaces.viewing import device_space, frame_geometry
from timing import median_time, reference_workload  # noqa: E402


def certified_shares(s, f1) -> list[tuple]:
    """Volume of the certified C2 of the box +-10/+-5/+-5 deg as a share of the exact C3 (null
    orientation), for the per-face tightening and the uniform theta * r_max of the first version,
    next to the uncertified grid's."""
    box = OrientationRange(np.array([-10.0, -5.0, -5.0]), np.array([10.0, 5.0, 5.0]))
    c3 = c2_space(s, f1.surface_points, world_rotations(f1.rotation, np.zeros((1, 3)))).volume
    geo = frame_geometry(s, s.reference, None)
    r_max = float(np.linalg.norm(geo.device.frustum.vertices + geo.c, axis=1).max())
    out = []
    for step in (2.5, 1.25):
        R = world_rotations(f1.rotation, box.grid(step))
        theta = box.cell_deviation(step)
        grid = c2_space(s, f1.surface_points, R).volume
        per_face = c2_certified(s, f1.surface_points, f1.rotation, box, step=step).volume
        uniform = device_space(s, s.reference, f1.surface_points, R, tighten=theta * r_max).volume
        out.append((step, len(R), grid / c3, per_face / c3, uniform / c3))
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args(argv)
    s = comet_pro_ae(projector=False)
    f0 = Feature.from_euler("f0", [0, 0, 0])
    f1 = Feature.from_euler("f1", [0, 0, 0], length=50)
    R1 = world_rotations(f0.rotation, [[170, 5, 45]])[0]
    ref = median_time(reference_workload, max(5, args.repeat // 3))
    rows = []

    def row(name, fn, repeat=args.repeat):
        t = median_time(fn, repeat)
        rows.append((name, t))
        return t

    row("C1 (halfspaces)", lambda: c1_space(s, f0.position, R1))
    row("C1 + vertices + volume", lambda: c1_space(s, f0.position, R1).volume)
    row("C3 exact + vertices + volume", lambda: c3_space(s, f1, R1).volume)
    ratios = {}
    for step, n in ((5, 27), (2.5, 75), (1, 363)):
        R = world_rotations(f0.rotation, euler_grid([-10, -5, -5], [10, 5, 5], [10, step, step]))
        assert len(R) == n
        th = row(f"C2 {n} orientations, halfspace (+ volume)",
                 lambda: c2_space(s, f0.position, R, engine="halfspace").volume)
        tm = row(f"C2 {n} orientations, manifold3d (+ volume)",
                 lambda: c2_space(s, f0.position, R, engine="manifold").volume, repeat=max(3, args.repeat // 10))
        ratios[n] = tm / th
    pts = np.random.default_rng(1).uniform(-1500, 1500, (1_000_000, 3))
    c3 = c3_space(s, f1, R1)
    t_c3 = median_time(lambda: c3.contains(pts), 3)
    R363 = world_rotations(f0.rotation, euler_grid([-10, -5, -5], [10, 5, 5], [10, 1, 1]))
    c2big = c2_space(s, f0.position, R363).convex.reduced()
    t_big = median_time(lambda: c2big.contains(pts[:100_000]), 3)
    print(f"contains, C3 ({len(c3.convex.A)} rows): {len(pts) / t_c3:,.0f} points/s; "
          f"C2 363 orientations reduced to {len(c2big.A)} facets: {100_000 / t_big:,.0f} points/s")
    print(f"reference workload: {ref * 1e3:.2f} ms")
    print(f"{'case':45s} {'median ms':>10s} {'x reference':>12s}")
    for name, t in rows:
        print(f"{name:45s} {t * 1e3:10.3f} {t / ref:12.4f}")
    for n, r in ratios.items():
        print(f"C2 {n} orientations: manifold3d / halfspace = {r:.1f}")
    shares = certified_shares(s, f1)
    print("certified range +-10/+-5/+-5 deg, 50 mm feature: volume as a share of the exact C3")
    for step, n, grid, per_face, uniform in shares:
        print(f"  step {step} deg ({n} nodes): grid only {grid:.1%}, certified per face {per_face:.1%}, "
              f"certified uniform theta*r_max {uniform:.1%}")
    return {"reference_s": ref, "rows": rows, "ratios": ratios, "certified": shares}


if __name__ == "__main__":
    main()
