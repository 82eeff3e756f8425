"""Benchmark of the C-space core (issue: analytic C-space library).

Times, in one run: C1, exact C3, and C2 with 27, 75 and 363 orientations for both engines
(halfspace and manifold3d), plus the manifold3d/halfspace ratio; then the certified
orientation ranges (+-5 and +-10 deg boxes): share of the robust set kept and seconds per
feature and device. Every time is also given as a ratio against a reference workload measured
in the same run (this machine is noisy).

    python bench/bench_cspace.py [--repeat 30] [--certified-only]
"""
from __future__ import annotations

import argparse

import numpy as np

from cspace_gym import Feature, OrientationRange, comet_pro_ae, euler_grid, world_rotations
from cspace_gym.spaces import c1_space, c2_certified, c2_space, c3_space
from cspace_gym.spaces.orientation_space import c2_sampled, rotation_tightening
from cspace_gym.spaces.viewing import device_space
from timing import median_time, reference_workload  # noqa: E402


BOXES = {"+-5/+-5/+-5": ([-5.0] * 3, [5.0] * 3), "+-10/+-5/+-5": ([-10.0, -5.0, -5.0], [10.0, 5.0, 5.0]),
         "+-10/+-10/+-10": ([-10.0] * 3, [10.0] * 3)}


def certified_shares(f1, steps=(2.5, 5.0), repeat: int = 3) -> list[dict]:
    """Certified C2 of Euler boxes (50 mm feature, COMET camera s1 and projector s2, lens and
    TCP frames): volume as a share of the robust set (Monte Carlo, 2000 orientations of the
    range, ``c2_sampled``) and of the exact C3 at the null orientation, next to the grid alone
    (an upper bound of the robust set) and to the nearest-node (first-order) tightening alone,
    and the seconds per feature and device (build + vertices + volume, median of ``repeat``),
    at each grid step of ``steps`` (deg)."""
    s = comet_pro_ae()
    out = []
    cases = [(name, step, frame, dev) for name in BOXES for step in steps for frame in (None, "tcp")
             for dev in s.device_names]
    for name, step, frame, dev in cases:
        box = OrientationRange(np.array(BOXES[name][0]), np.array(BOXES[name][1]))
        R = world_rotations(f1.rotation, box.grid(step))
        c3 = c2_space(s, f1.surface_points, world_rotations(f1.rotation, np.zeros((1, 3))), device=dev,
                      frame=frame).volume
        robust = c2_sampled(s, f1.surface_points, f1.rotation, box, 2000, np.random.default_rng(0),
                            device=dev, frame=frame).volume
        grid = c2_space(s, f1.surface_points, R, device=dev, frame=frame).volume
        first = device_space(s, dev, f1.surface_points, R, frame=frame, tighten=rotation_tightening(
            s, dev, frame, box.cell_deviation(step))).volume
        t = median_time(lambda: c2_certified(s, f1.surface_points, f1.rotation, box, step=step, device=dev,
                                             frame=frame).volume, repeat)
        cert = c2_certified(s, f1.surface_points, f1.rotation, box, step=step, device=dev, frame=frame).volume
        out.append({"box": name, "step": step, "frame": frame or "lens", "device": dev, "nodes": len(R),
                    "seconds": t, "certified_of_robust": cert / robust, "certified_of_c3": cert / c3,
                    "robust_of_c3": robust / c3, "grid_of_c3": grid / c3, "first_order_of_c3": first / c3})
    return out


RANGED = [("comet", None, ([-5.0, 10.0, -5.0], [5.0, 20.0, 5.0])),
          ("inspection", ("pa1", "t1"), ([-3.0, -3.0, -3.0], [3.0, 3.0, 3.0]))]


def ranged_occlusion(step: float = 2.5) -> list[dict]:
    """Built-in scenes with a certified range instead of their single orientation (``RANGED``:
    scene, features (None: all), Euler box): holes left by C6, C6 seconds and the integration's
    total, lens and TCP frames (no workspace)."""
    from cspace_gym.integrate import integrate
    from cspace_gym.scene import load_scene

    out = []
    for name, feats, (lo, hi) in RANGED:
        sc = load_scene(name)
        box = OrientationRange(np.array(lo), np.array(hi))
        R = world_rotations(sc.frame_rotation(), box.grid(step))
        features = sc.features if feats is None else [sc.feature(f) for f in feats]
        for frame in (None, "tcp"):
            res = integrate(sc.sensor, features, R, bodies=[sc.object_body, *sc.occluders], frame=frame,
                            certify=(box, step), volumes=False)
            c6 = next(st for st in res.steps if st.constraint == "C6")
            out.append({"scene": name, "features": [f.name for f in features], "box": (lo, hi),
                        "frame": frame or "lens", "orientations": len(R), "holes": len(res.space().holes),
                        "c6_s": c6.seconds, "total_s": res.seconds})
    return out


def core_rows(args, s, f0, f1, rows: list, ratios: dict) -> None:
    """C1, C3, C2 (both engines) and membership rates (the first table)."""
    R1 = world_rotations(f0.rotation, [[170, 5, 45]])[0]

    def row(name, fn, repeat=args.repeat):
        t = median_time(fn, repeat)
        rows.append((name, t))
        return t

    row("C1 (halfspaces)", lambda: c1_space(s, f0.position, R1))
    row("C1 + vertices + volume", lambda: c1_space(s, f0.position, R1).volume)
    row("C3 exact + vertices + volume", lambda: c3_space(s, f1, R1).volume)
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


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--certified-only", action="store_true", help="only the certified-range table")
    args = ap.parse_args(argv)
    s = comet_pro_ae(projector=False)
    f0 = Feature.from_euler("f0", [0, 0, 0])
    f1 = Feature.from_euler("f1", [0, 0, 0], length=50)
    ref = median_time(reference_workload, max(5, args.repeat // 3))
    rows, ratios = [], {}
    if not args.certified_only:
        core_rows(args, s, f0, f1, rows, ratios)
    print(f"reference workload: {ref * 1e3:.2f} ms")
    if rows:
        print(f"{'case':45s} {'median ms':>10s} {'x reference':>12s}")
    for name, t in rows:
        print(f"{name:45s} {t * 1e3:10.3f} {t / ref:12.4f}")
    for n, r in ratios.items():
        print(f"C2 {n} orientations: manifold3d / halfspace = {r:.1f}")
    shares = certified_shares(f1)
    print(f"certified range, 50 mm feature, COMET camera s1 / projector s2 "
          f"(robust set: Monte Carlo over 2000 orientations of the range)")
    print(f"{'box':16s} {'step':>4s} {'frame':5s} {'dev':3s} {'nodes':>5s} {'s/feature+device':>16s} {'x ref':>6s} "
          f"{'cert/robust':>11s} {'cert/C3':>8s} {'robust/C3':>9s} {'grid/C3':>8s} {'1st-order/C3':>12s}")
    for r in shares:
        print(f"{r['box']:16s} {r['step']:4.1f} {r['frame']:5s} {r['device']:3s} {r['nodes']:5d} {r['seconds']:16.3f} "
              f"{r['seconds'] / ref:6.2f} {r['certified_of_robust']:11.1%} {r['certified_of_c3']:8.1%} "
              f"{r['robust_of_c3']:9.1%} {r['grid_of_c3']:8.1%} {r['first_order_of_c3']:12.1%}")
    ranged = ranged_occlusion()
    print("built-in scenes with a certified range (step 2.5 deg): C6 holes and seconds")
    for r in ranged:
        print(f"  {r['scene']:10s} {','.join(r['features']):8s} box {r['box'][0]}..{r['box'][1]} {r['frame']:5s} "
              f"{r['orientations']} nodes: {r['holes']} holes, C6 {r['c6_s']:.3f} s ({r['c6_s'] / ref:.3f} x ref), "
              f"integration {r['total_s']:.3f} s")
    return {"reference_s": ref, "rows": rows, "ratios": ratios, "certified": shares, "ranged": ranged}


if __name__ == "__main__":
    main()
