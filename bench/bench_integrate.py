"""Benchmark of the integration strategy (issue: occlusion, multisensor, workspace).

In one run: the academic case (4 devices, 3 features, 2 occluders, shell workspace, all
features at once) -- all C-spaces for all 4 devices' positioning frames -- and the paper's C6
case (comet scene: occlusion space of f1 by kappa1); medians, with ratios against a fixed
numpy workload timed in the same run (this machine is noisy).

``--machined`` adds the realistic-scale scene (``machined``: a 22 578-triangle plate, 21
features, 5 clamps, COMET camera + projector, +-5 deg range): loading it (mesh generation),
the integration of every feature on its own (C1-C8 + exact C6), its total against the 10 s
target, the holes, the time to sample 1 000 poses of each non-empty space, and the peak RSS
of the process (target 2 GB).

    python bench/bench_integrate.py [--repeat 10] [--machined] [--machined-only]
"""
from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from cspace_gym.integrate import integrate_scene
from cspace_gym.scene import load_scene
from timing import median_cpu_time, median_time, reference_workload  # noqa: E402



def academic_all_devices(scene):
    res = integrate_scene(scene, volumes=False)
    return [res.space(d) for d in scene.sensor.device_names]


TARGET_MACHINED_S = 10.0
TARGET_RSS_GB = 2.0


def peak_rss_gb() -> float:
    """Peak resident set size of this process so far (Linux ru_maxrss is in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2 ** 20


def machined(ref: float) -> dict:
    """Every feature of the machined scene integrated on its own; see the module doc."""
    t = time.perf_counter()
    scene = load_scene("machined")
    t_load = time.perf_counter() - t
    rows, total, t_sample, cpu = [], 0.0, 0.0, 0.0
    for f in scene.features:
        t, c = time.perf_counter(), time.process_time()
        res = integrate_scene(scene, [f.name], volumes=False)
        dt = time.perf_counter() - t
        cpu += time.process_time() - c
        total += dt
        c6 = next((s.seconds for s in res.steps if s.constraint == "C6"), 0.0)
        holes = 0 if res.is_empty else len(res.space().holes)
        ts = 0.0
        if not res.is_empty:
            t = time.perf_counter()
            res.space().sample_poses(1000, np.random.default_rng(0))
            ts = time.perf_counter() - t
        t_sample += ts
        rows.append((f.name, dt, c6, holes, res.emptied_by, ts))
    print(f"machined scene: {len(scene.object_body.mesh.faces)} triangles, {len(scene.features)} features, "
          f"{len(scene.occluders)} occluders, {len(scene.rotations())} grid orientations; load {t_load:.2f} s "
          f"({t_load / ref:.1f}x reference)")
    print(f"{'feature':12s} {'integrate s':>11s} {'C6 s':>7s} {'holes':>6s} {'sample 1000 s':>13s}  emptied by")
    for name, dt, c6, holes, emp, ts in rows:
        print(f"{name:12s} {dt:11.3f} {c6:7.3f} {holes:6d} {ts:13.3f}  {emp or '-'}")
    rss = peak_rss_gb()
    print(f"machined: integration of all {len(rows)} features {total:.2f} s = {total / ref:.1f}x reference "
          f"(target {TARGET_MACHINED_S:.0f} s: {'met' if total <= TARGET_MACHINED_S else 'MISSED'} in this run; "
          f"CPU time of this process {cpu:.2f} s); "
          f"sampling 1000 poses of each: {t_sample:.2f} s in total; peak RSS {rss:.2f} GB "
          f"(target {TARGET_RSS_GB:.0f} GB: {'met' if rss <= TARGET_RSS_GB else 'MISSED'})")
    return {"load_s": t_load, "total_s": total, "cpu_s": cpu, "sample_s": t_sample, "rss_gb": rss, "rows": rows}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--machined", action="store_true", help="also the realistic-scale machined scene")
    ap.add_argument("--machined-only", action="store_true", help="only the machined scene")
    args = ap.parse_args(argv)
    ref = median_time(reference_workload, 5)
    if args.machined_only:
        print(f"reference workload: {ref * 1e3:.1f} ms (CPU time {median_cpu_time(reference_workload, 5) * 1e3:.1f} ms)")
        return machined(ref)
    academic, comet = load_scene("academic"), load_scene("comet")
    rows = [
        ("academic: joint C-spaces of s1..s4 (no volumes)", median_time(lambda: academic_all_devices(academic), args.repeat)),
        ("academic: the same + volume of the s1 space", median_time(lambda: integrate_scene(academic, volumes=False).space().volume, args.repeat)),
        ("comet (paper C6 case): joint space incl. occlusion", median_time(lambda: integrate_scene(comet, volumes=False), args.repeat)),
    ]
    res = integrate_scene(comet, volumes=False)
    c6 = [s for s in res.steps if s.constraint == "C6"][0]
    occl = []
    for _ in range(args.repeat):
        occl.append(next(s for s in integrate_scene(comet, volumes=False).steps if s.constraint == "C6").seconds)
    rows.append(("comet: occlusion step C6 alone (holes, both devices)", float(np.median(occl))))
    print(f"reference workload: {ref * 1e3:.1f} ms")
    print(f"{'case':55s} {'median ms':>10s} {'x reference':>12s}")
    for name, t in rows:
        print(f"{name:55s} {t * 1e3:10.1f} {t / ref:12.3f}")
    print(integrate_scene(academic).table())
    if args.machined:
        machined(ref)
    return rows, c6


if __name__ == "__main__":
    main()
